"""The free-English reader: descriptions as people write them, read into what each direction names.

free_text.py is the entry point (hints.py calls it for sentences in no template form); lexicon.py holds the
bundle's class words, items.py the grammar of direction phrases, clauses.py which class goes with which
direction, read_as.py the line that shows what was understood, words.py the English that names no class.
"""
