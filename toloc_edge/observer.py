"""The observer model: how a person's description arises from what is visible at a place (one home of its meaning).

Per direction, the visible classes form an ordered list, nearest first (the generator's full listing, which the
bundle's description grid stores at every 2 m cell). An observer names the class at rank r (0 = nearest) with
P(named | r, c) = clip(max(keep_floor, keep_first * keep_decay ** r) * salience(c)), and never beyond `max_named`
ranks; names a class that is not visible in that direction with a small probability (more when it is visible in a
neighbouring direction); may name what is underfoot as a related ground class; may leave a sentence out; says
"None" (or not) when it names nothing; and keeps the nearest-first order unless it shuffles.

The sampler that writes descriptions with these probabilities lives in maps/observer.py (the build side), the
likelihood that scores a description against a cell in toloc_edge/likelihood.py: both read the tables of one
ObserverParams, which a bundle carries in its manifest (`observer`), so the runtime needs no build code.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

# what is underfoot may be named as one of these instead (a person on a path says "road", in a park "grass")
RELATED_GROUND: dict[str, tuple[str, ...]] = {
    "road": ("path", "cycleway", "busway", "parking"),
    "path": ("road", "cycleway"),
    "cycleway": ("path", "road"),
    "busway": ("road",),
    "parking": ("road",),
    "grass": ("park", "playground", "forest"),
    "park": ("grass", "forest", "playground"),
    "playground": ("park", "grass"),
    "forest": ("park", "grass"),
}
# the directions a sentence's spurious class comes from, when it comes from a neighbouring direction
NEIGHBOURS: dict[str, tuple[str, ...]] = {
    "north": ("west", "east"),
    "south": ("west", "east"),
    "west": ("north", "south"),
    "east": ("north", "south"),
}
# probabilities are kept inside [PROB_EPS, 1 - PROB_EPS] so that a log-likelihood is always finite
PROB_EPS = 1e-9
# what a bundle's observer entry may hold (it is parsed before anything is trusted)
MAX_STYLES = 8
MAX_SALIENCE_CLASSES = 256
_FIELDS_FLOAT = (
    "keep_first",
    "keep_decay",
    "keep_floor",
    "spurious",
    "neighbour_share",
    "drop_sentence",
    "drop_top",
    "say_none",
    "shuffle",
    "related_ground",
    "spurious_once",
    "drop_one",
)


@dataclass(frozen=True)
class ObserverParams:
    """One observer's parameters (probabilities in [0, 1]; see the module docstring for their meaning)."""

    name: str
    keep_first: float = 1.0
    keep_decay: float = 1.0
    keep_floor: float = 1.0
    max_named: int | None = None
    salience: Mapping[str, float] = field(default_factory=dict)  # class -> factor on P(named); 1 when absent
    spurious: float = 0.0  # P(a sentence gains one class not visible in its direction)
    neighbour_share: float = 0.0  # share of spurious classes taken from the neighbouring directions' lists
    drop_sentence: float = 0.0  # P(a directional sentence is left out)
    drop_top: float = 0.0  # P(the sentence about what is underfoot is left out)
    say_none: float = 1.0  # P(a sentence that names nothing says "None" rather than being left out)
    shuffle: float = 0.0  # P(a sentence's classes are not in nearest-first order)
    related_ground: float = 0.0  # P(what is underfoot is named as a related ground class instead)
    spurious_once: float = 0.0  # P(a description gains one class not visible, in one of its stated directions)
    drop_one: float = 0.0  # P(one of a description's directional sentences is left out)

    def __post_init__(self) -> None:
        for key in _FIELDS_FLOAT:
            value = getattr(self, key)
            if not (isinstance(value, int | float) and 0.0 <= float(value) <= 1.0):
                raise ValueError(f"observer {self.name!r}: {key} must be a probability, got {value!r}")
        if self.max_named is not None and not (isinstance(self.max_named, int) and self.max_named >= 1):
            raise ValueError(f"observer {self.name!r}: max_named must be a positive integer or None")
        for cls, factor in self.salience.items():
            if not (isinstance(factor, int | float) and 0.0 <= float(factor) <= 10.0):
                raise ValueError(f"observer {self.name!r}: salience of {cls!r} must lie in [0, 10]")

    def keep_table(self, class_names: Sequence[str], ranks: int) -> np.ndarray:
        """[classes, ranks] float64: P(the visible class c at rank r is named)."""
        r = np.arange(ranks, dtype=np.float64)
        base = np.maximum(self.keep_floor, self.keep_first * self.keep_decay**r)
        if self.max_named is not None:
            base[self.max_named :] = 0.0
        factors = np.array([float(self.salience.get(c, 1.0)) for c in class_names], dtype=np.float64)
        return np.clip(factors[:, None] * base[None, :], 0.0, 1.0)

    @property
    def spurious_per_sentence(self) -> float:
        """P(a sentence gains a class not visible there), the once-per-description draw spread over 5 sentences."""
        return min(1.0, self.spurious + self.spurious_once / 5.0)

    def spurious_far(self, classes: int) -> float:
        """P(one given class is named in a direction where it is seen neither there nor next to it)."""
        return self.spurious_per_sentence * (1.0 - self.neighbour_share) / max(classes, 1)

    def spurious_near(self, neighbour_classes: float) -> float:
        """P(one given class is named in a direction where it is not seen but is seen in a neighbouring one),
        for a typical `neighbour_classes` seen there."""
        return self.spurious_per_sentence * self.neighbour_share / max(neighbour_classes, 1.0)

    def in_order(self) -> float:
        """P(two consecutive named classes are in nearest-first order): 1 unless the sentence was shuffled."""
        return 1.0 - self.shuffle / 2.0

    def to_manifest(self) -> dict[str, Any]:
        """The JSON/msgpack-ready dict a bundle carries (ObserverParams.from_manifest reads it back)."""
        out = asdict(self)
        out["salience"] = dict(sorted(self.salience.items()))
        return out

    @classmethod
    def from_manifest(cls, entry: Mapping[str, Any]) -> ObserverParams:
        """From a bundle manifest's `observer` dict; ValueError (or TypeError) for anything malformed."""
        if not isinstance(entry, Mapping):
            raise ValueError("observer entry must be a map")
        known = {f for f in cls.__dataclass_fields__}
        unknown = set(entry) - known
        if unknown:
            raise ValueError(f"observer entry has unknown keys {sorted(unknown)}")
        salience = entry.get("salience", {})
        if not isinstance(salience, Mapping) or len(salience) > MAX_SALIENCE_CLASSES:
            raise ValueError(f"observer salience must map at most {MAX_SALIENCE_CLASSES} class names to factors")
        if not all(isinstance(k, str) for k in salience):
            raise ValueError("observer salience must map class names to factors")
        kwargs = {k: v for k, v in entry.items() if k != "salience"}
        if not isinstance(kwargs.get("name", ""), str):
            raise ValueError("observer name must be a string")
        return cls(salience=dict(salience), **kwargs)


def clipped_log(p: np.ndarray | float) -> np.ndarray:
    """log of probabilities kept inside [PROB_EPS, 1 - PROB_EPS]."""
    return np.log(np.clip(np.asarray(p, dtype=np.float64), PROB_EPS, 1.0 - PROB_EPS))


@dataclass(frozen=True)
class Style:
    """One observer style with its prior weight."""

    weight: float
    params: ObserverParams


def default_search_styles() -> list[Style]:
    """The broad observer family the search assumes when it is not told who wrote a description (every bundle's
    manifest carries it; bundles without one get this): a careful lister, a short one and a loose one, each with
    room for every imperfection at a low rate. Written down, not fitted: a coordinate search on Helsinki select
    (tools/fit_search_styles: every probability and decay of each style moved up and down, judged by SR@10 over
    the eight calibration observers) found no move worth more than noise, the best +0.34 points of that mean
    (docs/results/search_styles_fit_select.json), so they stay as written."""
    careful = ObserverParams(
        "careful",
        keep_first=0.98,
        keep_decay=0.97,
        keep_floor=0.6,
        spurious=0.05,
        neighbour_share=0.5,
        say_none=0.9,
        shuffle=0.1,
        related_ground=0.05,
    )
    short = ObserverParams(
        "short",
        keep_first=0.95,
        keep_decay=0.6,
        keep_floor=0.03,
        spurious=0.2,
        neighbour_share=0.5,
        say_none=0.5,
        shuffle=0.5,
        related_ground=0.15,
    )
    loose = ObserverParams(
        "loose",
        keep_first=0.85,
        keep_decay=0.85,
        keep_floor=0.3,
        spurious=0.35,
        neighbour_share=0.5,
        say_none=0.5,
        shuffle=0.8,
        related_ground=0.2,
    )
    return [Style(1.0, careful), Style(1.0, short), Style(1.0, loose)]


def styles_from_manifest(entry: object) -> list[Style]:
    """The styles of a bundle manifest's `observer` entry ({"styles": [{"weight": w, **params}, ...]})."""
    if not isinstance(entry, dict) or not isinstance(entry.get("styles"), list) or not entry["styles"]:
        raise ValueError("observer entry must hold a non-empty list of styles")
    if len(entry["styles"]) > MAX_STYLES:
        raise ValueError(f"observer entry holds more than {MAX_STYLES} styles")
    out = []
    for style in entry["styles"]:
        if not isinstance(style, dict):
            raise ValueError("each observer style must be a map")
        params = dict(style)
        weight = params.pop("weight", None)
        if not isinstance(weight, int | float) or not weight > 0:
            raise ValueError("each observer style needs a positive weight")
        out.append(Style(float(weight), ObserverParams.from_manifest(params)))
    return out


def styles_to_manifest(styles: Sequence[Style]) -> dict[str, object]:
    """The manifest entry of a list of styles (styles_from_manifest reads it back)."""
    return {"styles": [{"weight": s.weight, **s.params.to_manifest()} for s in styles]}
