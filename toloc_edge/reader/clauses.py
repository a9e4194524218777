"""Which direction each class of a sentence belongs to, from where the items lie.

A sentence is cut into chunks at separators (",", ":", ";", dashes) and, inside a chunk, at a joining word that
has a direction on both sides ("a road to the north and a bench to the east"). A chunk with one direction gives
it all its classes. A chunk with several reads in its own style: direction first ("to the north a road, to the
south ...") gives each class the direction before it; class first ("a road to the north") the direction after
it. A chunk without a direction continues a list: "north: road, sidewalk" gives sidewalk to the chunk before;
"a bench, a tree and a lamp to the east" to the chunk after, when the sentence is written class first.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

from toloc_edge.reader import words as w
from toloc_edge.reader.items import Item

_SPLIT_JOINERS = frozenset({"and", "with", "but", "while", "whereas", "plus", "then", "also", "whilst", "there"})
_MERGE_JOINERS = frozenset({"and", "or"})


@dataclass
class Chunk:
    """Items of one piece of a sentence, and the direction items among them."""

    items: list[Item]
    ends_with: str = ""  # the separator after the chunk, "" at the end of the sentence
    dirs: list[Item] = field(default_factory=list)

    @property
    def bare(self) -> bool:
        """Whether the chunk is a direction and nothing else ("to my north")."""
        return bool(self.dirs) and all(it.kind in {"D", "J"} for it in self.items)

    def __post_init__(self) -> None:
        strong = [it for it in self.items if it.kind == "D" and not it.weak]
        self.dirs = strong or [it for it in self.items if it.kind == "D"]

    @property
    def class_first(self) -> bool:
        """Whether a class comes before the first direction ("a road to the north")."""
        first_dir = self.dirs[0].pos if self.dirs else 1 << 30
        return any(it.kind in {"C", "E"} and it.pos < first_dir for it in self.items)


# the owner of what follows "with" after an underfoot phrase: only a bare direction list after it may take it
AFTER_WITH = Item("D", -1, "with")


def merge_directions(items: list[Item]) -> list[Item]:
    """Join direction items with nothing between them but "and"/"or" (or commas before a colon): "north and
    west: road". An unreadable direction next to a readable one gives way to it ("behind me to the south"); such
    neighbours are joined first, so that "in front of me to the north, behind me to the south" is two
    directions, not a list of three."""
    items = _join_adjacent(items)
    out: list[Item] = []
    i = 0
    while i < len(items):
        item = items[i]
        if item.kind != "D":
            out.append(item)
            i += 1
            continue
        group, j, commas = [item], i + 1, False
        while j < len(items):
            k, comma = j, False
            while k < len(items) and _between_directions(items[k]):
                comma = comma or items[k].kind == "S"
                k += 1
            if k < len(items) and _mergeable(group[-1]) and _mergeable(items[k]):
                group.append(items[k])
                commas, j = commas or comma, k + 1
            else:
                break
        colon_after = j < len(items) and items[j].kind == "S" and items[j].text in {":", "-", "–", "—"}
        if commas and not colon_after and len(group) < 3:
            out.append(item)
            i += 1
            continue
        out.append(_joined(group))
        i = j
    return out


def _join_adjacent(items: list[Item]) -> list[Item]:
    """Each run of mergeable direction items with nothing between them joined into one (_joined)."""
    out: list[Item] = []
    run: list[Item] = []
    for item in [*items, None]:
        if item is not None and item.kind == "D" and _mergeable(item):
            run.append(item)
            continue
        if run:
            out.append(_joined(run) if len(run) > 1 else run[0])
            run = []
        if item is not None:
            out.append(item)
    return out


def _mergeable(item: Item) -> bool:
    """A direction that may join a group: not "the rest", not one bound to its object ("next to a bench",
    "I am north of the park")."""
    return item.kind == "D" and item.dirs != ("rest",) and not item.bind_after


def _between_directions(item: Item) -> bool:
    """Whether an item may stand between two directions that name one group: "and", "or", a comma."""
    return (item.kind == "J" and item.text in _MERGE_JOINERS) or (item.kind == "S" and item.text == ",")


def _joined(group: list[Item]) -> Item:
    """One direction item for a group: the union of the readable directions, strong beating weak."""
    strong = [g for g in group if not g.weak] or group
    readable = [g for g in strong if g.dirs] or strong
    dirs = tuple(dict.fromkeys(d for g in readable for d in g.dirs))
    first = readable[0]
    return Item("D", first.pos, first.text, dirs=dirs, bind_after=readable[-1].bind_after, weak=first.weak)


def chunks(items: list[Item]) -> list[Chunk]:
    """The sentence's chunks: cut at separators, then at joining words between two directions."""
    pieces: list[list[Item]] = [[]]
    ends: list[str] = [""]
    for item in items:
        if item.kind == "S":
            if pieces[-1]:
                ends[-1] = item.text
                pieces.append([])
                ends.append("")
        else:
            pieces[-1].append(item)
    out: list[Chunk] = []
    for piece, end in zip(pieces, ends, strict=True):
        if piece:
            parts = _split_at_joiners(piece)
            parts[-1].ends_with = end
            out.extend(parts)
    return out


def _split_at_joiners(piece: list[Item]) -> list[Chunk]:
    """Cut a piece at the joining word between each pair of strong directions: for a direction-first piece the
    last joiner before the second direction, for a class-first piece the first joiner after the first."""
    chunk = Chunk(piece)
    strong = [it for it in chunk.dirs if not it.weak]
    if len(strong) < 2:
        return [chunk]
    class_first = chunk.class_first
    cuts: list[int] = []
    for a, b in itertools.pairwise(strong):
        joiners = [
            k for k, it in enumerate(piece) if it.kind == "J" and it.text in _SPLIT_JOINERS and a.pos < it.pos < b.pos
        ]
        if joiners:
            cuts.append(joiners[0] if class_first else joiners[-1])
    out, start = [], 0
    for cut in cuts:
        if piece[start:cut]:
            out.append(Chunk(piece[start:cut]))
        start = cut + 1
    if piece[start:]:
        out.append(Chunk(piece[start:]))
    return out


def _next_dir(dirs: list[Item], item: Item) -> Item | None:
    """The direction item after `item` in the chunk."""
    return next((d for d in dirs if d.pos > item.pos), None)


def owners(chunk: Chunk) -> list[tuple[Item, Item | None]]:
    """(item, the direction item it belongs to, or None when the chunk has no direction for it) for every class,
    emptiness, negation and unknown word of the chunk."""
    content = [it for it in chunk.items if it.kind in {"C", "E", "N", "X", "U"}]
    dirs = chunk.dirs
    if not dirs:
        return [(it, None) for it in content]
    if len(dirs) == 1:
        only = dirs[0]
        if only.bind_after:
            # "I'm on a road with buildings on both sides": what follows "with" is not underfoot
            ends = [it.pos for it in chunk.items if it.kind == "J" and it.text == "with" and it.pos > only.pos]
            stop = ends[0] if ends and only.dirs == ("top",) else 1 << 30
            return [
                (it, only if only.pos < it.pos < stop else (AFTER_WITH if it.pos > stop else None)) for it in content
            ]
        return [(it, only) for it in content]
    class_first = chunk.class_first
    out: list[tuple[Item, Item | None]] = []
    for it in content:
        before = [d for d in dirs if d.pos < it.pos]
        after = [d for d in dirs if d.pos > it.pos and not d.bind_after]
        if (
            before
            and before[-1].bind_after
            and (not before[-1].dirs or before[-1].text in w.BESIDE_WORDS)
            and after
            and _next_dir(dirs, before[-1]) is after[0]
        ):
            out.append((it, after[0]))  # "near a parking lot to my east": the lot lies east
        elif before and before[-1].bind_after:
            out.append((it, before[-1]))
        elif class_first:
            out.append((it, after[0] if after else (before[-1] if before else None)))
        else:
            out.append((it, before[-1] if before else dirs[0]))
    return out
