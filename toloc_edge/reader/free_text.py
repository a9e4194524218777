"""Reading descriptions in free English: per sentence, what each direction names, denies or says is empty.

The entry point of the free reader: toloc_edge/hints.py sends it every sentence that is not in a template form.
Words come from the bundle's lexicon (lexicon.py), direction phrases from items.py, the grouping of classes
under directions from clauses.py. A sentence without any direction continues the one before only when it says
so ("There is also a bench.") or when the one before was a heading ("North:" then "- road" on the next line);
otherwise what it names cannot be placed and is reported, never guessed.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from toloc_edge.reader import words as w
from toloc_edge.reader.clauses import AFTER_WITH, Chunk, chunks, merge_directions, owners
from toloc_edge.reader.items import ALL, REST, Item, ItemReader, facings, tokens
from toloc_edge.reader.lexicon import Lexicon


@dataclass
class Statement:
    """What one sentence says of one direction."""

    sentence: int
    direction: str
    classes: list[str] = field(default_factory=list)
    denied: list[str] = field(default_factory=list)
    empty: bool = False


@dataclass
class FreeReading:
    """The statements of the free sentences of a text in text order, the words that name no class, and the class
    words named where no direction can be read ("on my left" with no facing, "next to a river", "north of the
    church"), as written, unless the text places their class elsewhere."""

    statements: list[Statement]
    unknown_words: list[str]
    unplaced: list[str] = field(default_factory=list)


class FreeReader:
    """Reads free English with one bundle's class names and lexicon."""

    def __init__(self, class_names: Sequence[str], lexicon: Mapping[str, Any] | None) -> None:
        self.lexicon = Lexicon(class_names, lexicon)
        self._items = ItemReader(self.lexicon)

    def read(self, sentences: Sequence[tuple[int, str]]) -> FreeReading:
        """Statements of (index, sentence) pairs; facings ("facing north") hold across the whole text."""
        toks = [tokens(text) for _, text in sentences]
        offsets, total = [], 0
        for row in toks:
            offsets.append(total)
            total += len(row)
        faced = facings([t for row in toks for t in row])
        statements: list[Statement] = []
        unknown: list[str] = []
        unplaced_classes: list[Item] = []
        heading: Item | None = None
        last_dir: Item | None = None
        rest: list[tuple[int, list[Item], tuple[str, ...]]] = []
        for (index, _), row, offset in zip(sentences, toks, offsets, strict=True):
            items = merge_directions(self._items.items(row, faced, offset))
            if not any(it.kind in {"C", "D", "E"} for it in items):
                continue
            groups, unplaced = _assign(chunks(items))
            if not any(it.kind == "D" for it in items):
                carry = heading or (last_dir if w.CONTINUATION_WORDS.intersection(row) else None)
                if carry is not None:
                    groups, unplaced = [(carry, unplaced)], []
            else:
                heading = _heading(chunks(items))
                last_dir = next((it for it in reversed(items) if it.kind == "D" and it.dirs), last_dir)
            unknown.extend(it.text for it in unplaced if it.kind == "U")
            unplaced_classes.extend(it for it in unplaced if it.kind == "C")
            for target, owned in groups:
                unknown.extend(it.text for it in owned if it.kind == "U")
                if target.dirs[:1] == REST:
                    rest.append((index, owned, target.dirs[1:]))
                elif not target.dirs:
                    unplaced_classes.extend(it for it in owned if it.kind == "C")
                else:
                    statements.extend(_statements(index, target.dirs, owned))
        said = {s.direction for s in statements if s.classes or s.empty}
        for index, owned, excepted in rest:
            statements.extend(_statements(index, tuple(d for d in ALL if d not in said and d not in excepted), owned))
        placed = {c for st in statements for c in (*st.classes, *st.denied)}
        unplaced_words = [it.text for it in unplaced_classes if it.cls not in placed]
        return FreeReading(statements, unknown, list(dict.fromkeys(unplaced_words)))


def _heading(parts: list[Chunk]) -> Item | None:
    """The direction of a sentence that ends in a bare direction ("North:"), which the next lines list under."""
    last = parts[-1] if parts else None
    if last is None or len(last.dirs) != 1 or not last.dirs[0].dirs:
        return None
    return last.dirs[0] if all(it.kind in {"D", "J"} for it in last.items) else None


def _assign(parts: list[Chunk]) -> tuple[list[tuple[Item, list[Item]]], list[Item]]:
    """(direction item, its items in order) for a sentence's chunks, and the items no direction could take."""
    groups: dict[int, tuple[Item, list[Item]]] = {}
    unplaced: list[Item] = []
    last_chunk: dict[int, int] = {}
    for c, chunk in enumerate(parts):
        if c and _which_chunk(chunk):
            _move_last_class(parts[c - 1], chunk.dirs[0], groups, unplaced)
            continue
        for item, owner in owners(chunk):
            if owner is AFTER_WITH:
                bare = c + 1 < len(parts) and not any(it.kind in {"C", "E", "U"} for it in parts[c + 1].items)
                owner = parts[c + 1].dirs[0] if bare and parts[c + 1].dirs else None
                if owner is None:
                    unplaced.append(item)
                    continue
            target = owner or _neighbour(parts, c)
            if target is None:
                unplaced.append(item)
                continue
            group = groups.setdefault(id(target), (target, []))[1]
            if last_chunk.setdefault(id(target), c) != c:
                group.append(Item("X", item.pos, ","))  # a negation ends with its chunk
                last_chunk[id(target)] = c
            group.append(item)
    return list(groups.values()), unplaced


_HEADING_MARKS = frozenset({":", "-", "–", "—"})


def _neighbour(parts: list[Chunk], c: int) -> Item | None:
    """The direction a chunk without one continues: the list before it, or in a class-first sentence the
    direction after it."""
    prev = next((parts[k] for k in range(c - 1, -1, -1) if _placing(parts[k])), None)
    nxt = next((parts[k] for k in range(c + 1, len(parts)) if _placing(parts[k])), None)
    if nxt is not None and nxt.class_first and (prev is None or prev.class_first):
        return next((d for d in nxt.dirs if not d.bind_after), nxt.dirs[0])
    prev_lists = prev is not None and not (prev.class_first and prev.ends_with not in _HEADING_MARKS)
    if nxt is not None and nxt.bare and nxt.ends_with not in _HEADING_MARKS and not prev_lists:
        return nxt.dirs[0]  # "a bench, a bin, to my north"
    if prev is not None:
        return prev.dirs[-1]
    if nxt is not None:
        return nxt.dirs[0]
    return None


def _which_chunk(chunk: Chunk) -> bool:
    """ ", which is to my north": a direction for the thing just named, and nothing else."""
    first = chunk.items[0]
    return (
        first.kind == "J"
        and first.text == "which"
        and len(chunk.dirs) == 1
        and bool(chunk.dirs[0].dirs)
        and not any(it.kind in {"C", "E", "N"} for it in chunk.items)
    )


def _move_last_class(
    prev: Chunk, target: Item, groups: dict[int, tuple[Item, list[Item]]], unplaced: list[Item]
) -> None:
    """Give the last class of the chunk before to `target`, taking it from where it was put."""
    last = next((it for it in reversed(prev.items) if it.kind == "C"), None)
    if last is None:
        return
    for _, owned in groups.values():
        if any(it is last for it in owned):
            owned[:] = [it for it in owned if it is not last]
    unplaced[:] = [it for it in unplaced if it is not last]
    groups.setdefault(id(target), (target, []))[1].append(last)


def _placing(chunk: Chunk) -> bool:
    """Whether a chunk has a direction that other chunks may continue (not only "next to a ...")."""
    return any(d.dirs or not d.bind_after for d in chunk.dirs)


def _statements(index: int, dirs: tuple[str, ...], owned: list[Item]) -> list[Statement]:
    """One statement per direction: the classes named, those negated ("no buildings"), and "nothing there"."""
    named: list[str] = []
    denied: list[str] = []
    negated, empty = False, False
    for item in owned:
        if item.kind == "N":
            negated = True
        elif item.kind == "X":
            negated = False
        elif item.kind == "E":
            empty = empty or not negated or item.text in {"anything", "thing", "much"}
        elif item.kind == "C":
            (denied if negated else named).append(item.cls)
    denied = [c for c in dict.fromkeys(denied) if c not in named]
    return [Statement(index, d, list(named), list(denied), empty and not named) for d in dirs]
