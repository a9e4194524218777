"""The bundle's lexicon at run time: which words name which class, found through plurals and small typos.

Built once per bundle from the manifest's templates.lexicon (maps/lexicon.py writes it); a bundle without one is
read with its class names alone. A word is looked up as written, then as a singular ("benches" -> "bench",
"lorries" -> "lorry"), then, when it is no known English word and long enough, as the one lexicon word within a
small edit distance (jellyfish's Damerau-Levenshtein: "sidewlak" -> "sidewalk"); a four-letter word only as two
neighbouring letters swapped ("raod" -> "road"). A typo that lies as near to two lexicon words is left unknown,
never guessed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

from toloc_edge.reader.words import FILLER, SCENE_NOUNS

# the shortest word a typo is corrected in, and the edit distance allowed by word length
MIN_TYPO_CHARS = 5
# English words one neighbour swap away from a short lexicon word: never read as its typo ("flower pots")
SWAP_LOOKALIKES = frozenset({"pots", "polo", "bran", "fats", "lien", "mats", "seta", "sing", "mali", "mani",
                             "foto", "bere"})  # fmt: skip
LONG_WORD_CHARS = 9


def max_typo_edits(word: str) -> int:
    """Edits allowed between a word and the lexicon word it is read as: 1, or 2 from LONG_WORD_CHARS letters."""
    return 2 if len(word) >= LONG_WORD_CHARS else 1


class Lexicon:
    """Phrases (tuples of words) -> class, longest first by first word, with plural and typo lookup of words."""

    def __init__(self, class_names: Sequence[str], lexicon: Mapping[str, Any] | None) -> None:
        phrases: dict[tuple[str, ...], str] = {}
        for name in class_names:
            phrases[tuple(name.casefold().split())] = name
        for name, words in (lexicon or {}).get("classes", {}).items():
            if name in class_names:
                for phrase in words:
                    phrases.setdefault(tuple(phrase.casefold().split()), name)
        # every word in its singular where the lexicon has one: "row of trees" matches "rows of tree" too
        self._written: frozenset[str] = frozenset(w for words in phrases for w in words)
        self._by_first: dict[str, list[tuple[tuple[str, ...], str]]] = {}
        for words, name in phrases.items():
            canonical = tuple(self._singular(w) for w in words)
            self._by_first.setdefault(canonical[0], []).append((canonical, name))
        for entries in self._by_first.values():
            entries.sort(key=lambda entry: -len(entry[0]))
        self.vocabulary: frozenset[str] = frozenset(
            w for entries in self._by_first.values() for p, _ in entries for w in p
        )
        self._by_initial: dict[str, list[str]] = {}
        for word in sorted(self.vocabulary):
            if len(word) >= MIN_TYPO_CHARS - 1:
                self._by_initial.setdefault(word[0], []).append(word)
        self.word = lru_cache(maxsize=4096)(self._word)

    def _word(self, token: str) -> tuple[str | None, bool]:
        """(the lexicon word a token is read as or None, whether it was a typo)."""
        word = self._singular(token)
        if word in self.vocabulary:
            return word, False
        if token in FILLER or token in SCENE_NOUNS or not token.isalpha() or len(token) < MIN_TYPO_CHARS - 1:
            return None, False
        if len(token) < MIN_TYPO_CHARS:
            return (None, False) if token in SWAP_LOOKALIKES else (self._swapped(token), True)
        return next((hit for form in (token, *_singulars(token)) if (hit := self._typo(form))), None), True

    def _swapped(self, token: str) -> str | None:
        """A short word's one typo read: two neighbouring letters after the first swapped ("raod" -> "road"),
        when exactly one lexicon word results."""
        hits = {
            swapped
            for k in range(1, len(token) - 1)
            if (swapped := token[:k] + token[k + 1] + token[k] + token[k + 2 :]) != token and swapped in self.vocabulary
        }
        return hits.pop() if len(hits) == 1 else None

    def _singular(self, token: str) -> str:
        """The token's singular when the lexicon writes one ("benches" -> "bench"), else the token."""
        return next((s for s in _singulars(token) if s in self._written), token)

    def _typo(self, token: str) -> str | None:
        """The one lexicon word within the allowed edits (same first letter), else None."""
        from jellyfish import damerau_levenshtein_distance

        limit = max_typo_edits(token)
        best: list[str] = []
        best_d = limit + 1
        for word in self._by_initial.get(token[0], ()):
            if abs(len(word) - len(token)) > limit:
                continue
            d = damerau_levenshtein_distance(token, word)
            if d > limit:
                continue
            if d < best_d:
                best, best_d = [word], d
            elif d == best_d:
                best.append(word)
        return best[0] if len(best) == 1 else None

    def compound(self, token: str) -> str | None:
        """The class of a two-word phrase written as one word ("firehydrant", "trashcan"), or None."""
        if len(token) < 6 or not token.isalpha():
            return None
        for k in range(3, len(token) - 2):
            first, second = self._singular(token[:k]), self._singular(token[k:])
            for phrase, name in self._by_first.get(first, ()):
                if phrase == (first, second):
                    return name
        return None

    def match(self, words: Sequence[str | None], i: int) -> tuple[str, int] | None:
        """(class, words used) of the longest phrase starting at words[i], or None."""
        first = words[i]
        if first is None:
            return None
        for phrase, name in self._by_first.get(first, ()):
            n = len(phrase)
            if n == 1 or tuple(words[i : i + n]) == phrase:
                return name, n
        return None


def _singulars(token: str) -> tuple[str, ...]:
    """Singular forms a plural may come from, most likely first."""
    out: list[str] = []
    if token.endswith("ies") and len(token) > 4:
        out.append(token[:-3] + "y")
    if token.endswith("es") and len(token) > 3:
        out.append(token[:-2])
    if token.endswith("s") and len(token) > 2:
        out.append(token[:-1])
    if token.endswith("ves"):
        out.append(token[:-3] + "f")
    return tuple(out)
