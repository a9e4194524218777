"""Observer presets and the sampler that writes descriptions the way they say (toloc_edge.observer: the model).

A preset names one parameter set. `full` is the generator's own listing (every visible class, nearest first),
`nearest-K` names at most the K nearest, `drop` leaves classes and sentences out at random, `casual` mixes every
kind of imperfection a person shows (a few salient things, far ones rarely, a class put in the neighbouring
direction, a related word for what is underfoot, a sentence forgotten, "nothing" said or not, order loose), and
`mix` is the realistic mix measured in issue 25 (each class kept with p 0.85, a spurious class with p 0.3, a
direction left out with p 0.1, order shuffled); `omit-one` is the full listing with one directional sentence left
out of every description. The broad family the runtime's search assumes lives beside the
model (toloc_edge.observer.default_search_styles).

The sampler is deterministic for a seed: one numpy Generator draws every choice in a fixed order.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from maps.directions import DIRECTIONS
from maps.taxonomy import ALL_CLASSES, AREA_CLASSES, WAY_CLASSES
from maps.templates import sentence
from toloc_edge.observer import NEIGHBOURS, RELATED_GROUND, ObserverParams

_NEAREST = re.compile(r"nearest-([1-9][0-9]?)")
# how much more often a person names a class than the observer's base rate says: big, common things more,
# small street furniture less (a guess of ours, written down; the search's broad model does not rely on it)
CASUAL_SALIENCE: dict[str, float] = {
    **{c: 1.0 for c in AREA_CLASSES},
    **{c: 0.9 for c in WAY_CLASSES},
    "building": 1.1,
    "road": 1.1,
    "kerb": 0.5,
    "junction": 0.4,
    "stop area": 0.4,
    "pole": 0.5,
    "street cabinet": 0.5,
    "fire hydrant": 0.6,
    "waste basket": 0.6,
}
PRESETS: dict[str, ObserverParams] = {
    "full": ObserverParams("full"),
    "drop": ObserverParams("drop", keep_first=0.8, keep_floor=0.8, drop_sentence=0.15),
    "casual": ObserverParams(
        "casual",
        keep_first=0.95,
        keep_decay=0.85,
        keep_floor=0.25,
        salience=CASUAL_SALIENCE,
        spurious=0.2,
        neighbour_share=0.6,
        drop_sentence=0.1,
        drop_top=0.05,
        say_none=0.6,
        shuffle=0.4,
        related_ground=0.15,
    ),
    "mix": ObserverParams("mix", keep_first=0.85, keep_floor=0.85, spurious_once=0.3, drop_one=0.1, shuffle=1.0),
    "omit-one": ObserverParams("omit-one", drop_one=1.0),
}
PRESET_NAMES = (*PRESETS, "nearest-K")


def preset(name: str) -> ObserverParams:
    """The parameters of a preset: one of PRESETS or `nearest-K` (1 <= K <= 99); ValueError otherwise."""
    if name in PRESETS:
        return PRESETS[name]
    m = _NEAREST.fullmatch(name)
    if m is None:
        raise ValueError(f"unknown observer {name!r} (one of {', '.join(PRESET_NAMES)})")
    return ObserverParams(name, max_named=int(m.group(1)))


def observe(params: ObserverParams, visible: np.ndarray, rng: np.random.Generator) -> list[list[int] | None]:
    """One description drawn from the visible lists of one place: codes [5, S] (class index + 1, nearest first, as
    maps.visibility.ordered_codes writes them) -> per direction the class indices named in the order said, [] for
    "nothing there", None for a sentence left out. At least one sentence is always said."""
    seen = [[int(c) - 1 for c in row if c] for row in visible]
    keep = params.keep_table(ALL_CLASSES, max(len(ALL_CLASSES), 1))
    out: list[list[int] | None] = []
    for d in range(len(DIRECTIONS)):
        drop = params.drop_top if d == 0 else params.drop_sentence
        left_out = rng.random() < drop
        named = [c for r, c in enumerate(seen[d]) if rng.random() < keep[c, r]]
        if d == 0 and params.related_ground > 0:
            named = [_related(c, rng) if rng.random() < params.related_ground else c for c in named]
        if rng.random() < params.spurious:
            extra = _spurious(params, seen, d, rng)
            if extra is not None and extra not in named:
                named.insert(int(rng.integers(len(named) + 1)), extra)
        if len(named) > 1 and rng.random() < params.shuffle:
            named = [named[i] for i in rng.permutation(len(named))]
        named = list(dict.fromkeys(named))
        if left_out or (not named and rng.random() >= params.say_none):
            out.append(None)
        else:
            out.append(named)
    directional = [d for d in range(1, len(out)) if out[d] is not None]
    if directional and rng.random() < params.drop_one:
        out[directional[int(rng.integers(len(directional)))]] = None
    stated = [d for d in range(len(out)) if out[d] is not None]
    if stated and rng.random() < params.spurious_once:
        d = stated[int(rng.integers(len(stated)))]
        extra = _spurious(params, seen, d, rng)
        named_d = out[d]
        if extra is not None and named_d is not None and extra not in named_d:
            named_d.insert(int(rng.integers(len(named_d) + 1)), extra)
    if all(n is None for n in out):
        out[0] = [c for c in seen[0] if keep[c, 0] > 0][:1]
    return out


def _related(cls: int, rng: np.random.Generator) -> int:
    """A related ground class of `cls` (itself when it has none)."""
    related = RELATED_GROUND.get(ALL_CLASSES[cls], ())
    return ALL_CLASSES.index(related[int(rng.integers(len(related)))]) if related else cls


def _spurious(params: ObserverParams, seen: list[list[int]], d: int, rng: np.random.Generator) -> int | None:
    """A class not seen in direction d: from a neighbouring direction's list (neighbour_share), else any class."""
    here = set(seen[d])
    if rng.random() < params.neighbour_share:
        near = [c for n in NEIGHBOURS.get(DIRECTIONS[d], ()) for c in seen[DIRECTIONS.index(n)] if c not in here]
        if near:
            return near[int(rng.integers(len(near)))]
        return None
    others = [c for c in range(len(ALL_CLASSES)) if c not in here]
    return others[int(rng.integers(len(others)))] if others else None


def sentences_of(description: Sequence[list[int] | None]) -> tuple[str, ...]:
    """The five hint sentences of a description in the templates, "" for a sentence left out."""
    return tuple(
        "" if named is None else sentence(direction, [ALL_CLASSES[c] for c in named])
        for direction, named in zip(DIRECTIONS, description, strict=True)
    )


def observe_many(params: ObserverParams, visible: np.ndarray, seed: int) -> list[tuple[str, ...]]:
    """Sentences of one description per place, codes [n, 5, S], seeded (the same seed, the same sentences)."""
    rng = np.random.default_rng(seed)
    return [sentences_of(observe(params, codes, rng)) for codes in visible]
