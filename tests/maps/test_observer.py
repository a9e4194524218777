"""Observer presets and the sampler: seeded, the full preset is the generator itself, each preset does what it says."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from maps.directions import DIRECTIONS
from maps.observer import PRESETS, observe, observe_many, preset
from maps.taxonomy import ALL_CLASSES
from toloc_edge.hint_match import encode


def _visible(rng: np.random.Generator, places: int = 200) -> np.ndarray:
    """Random visible lists, nearest first: [places, 5, S] codes."""
    return np.stack(
        [
            encode([list(rng.permutation(len(ALL_CLASSES))[: rng.integers(0, 9)]) for _ in DIRECTIONS], 49)
            for _ in range(places)
        ]
    )


def _listed(codes: np.ndarray) -> list[list[int]]:
    return [[int(c) - 1 for c in row if c] for row in codes]


def test_the_same_seed_writes_the_same_sentences() -> None:
    visible = _visible(np.random.default_rng(0))
    for name in (*PRESETS, "nearest-2"):
        assert observe_many(preset(name), visible, seed=5) == observe_many(preset(name), visible, seed=5)
    assert observe_many(preset("casual"), visible, seed=5) != observe_many(preset("casual"), visible, seed=6)


def test_the_full_observer_names_every_visible_class_in_order() -> None:
    visible = _visible(np.random.default_rng(1))
    rng = np.random.default_rng(0)
    for codes in visible:
        assert observe(preset("full"), codes, rng) == _listed(codes)


def test_nearest_k_names_the_k_nearest_only() -> None:
    visible = _visible(np.random.default_rng(2))
    rng = np.random.default_rng(0)
    for codes in visible:
        said = observe(preset("nearest-3"), codes, rng)
        assert said == [row[:3] for row in _listed(codes)]


def test_casual_descriptions_are_short_true_mostly_and_sometimes_silent() -> None:
    visible = _visible(np.random.default_rng(3), places=600)
    rng = np.random.default_rng(0)
    said = [observe(preset("casual"), codes, rng) for codes in visible]
    seen = [_listed(codes) for codes in visible]
    left_out = sum(s is None for desc in said for s in desc[1:]) / (4 * len(said))
    named = [c for desc, truth in zip(said, seen, strict=True) for d, s in enumerate(desc) if s for c in s]
    true = [c in truth[d] for desc, truth in zip(said, seen, strict=True) for d, s in enumerate(desc) if s for c in s]
    assert 0.05 < left_out < 0.3
    assert 0.75 < np.mean(true) < 1.0 and len(named) < sum(len(r) for t in seen for r in t)
    assert all(any(s is not None for s in desc) for desc in said)


def test_an_unknown_preset_is_refused_with_the_names_it_knows() -> None:
    with pytest.raises(ValueError, match="casual"):
        preset("chatty")
    with pytest.raises(ValueError):
        preset("nearest-0")


def test_maps_build_writes_an_observers_sentences_at_the_generators_positions(
    crop_dataset_dir: Path, tmp_path: Path
) -> None:
    from maps.build import BuildOptions, build_dataset
    from maps.dataset import load_dataset
    from tests.maps.conftest import CROP

    out = tmp_path / "casual"
    build_dataset(CROP, out, BuildOptions(stride_m=10.0, seed=0, observer="casual"))
    said, plain = load_dataset(out), load_dataset(crop_dataset_dir)
    assert said.meta["observer"] == "casual" and plain.meta["observer"] == "generator"
    pairs = list(zip(said.queries("val"), plain.queries("val"), strict=True))
    assert all(a.position_xy == b.position_xy for a, b in pairs)
    assert sum(a.hints != b.hints for a, b in pairs) > len(pairs) // 2
    assert any("" in a.hints for a, _ in pairs)  # some sentences left out
    again = tmp_path / "again"
    build_dataset(CROP, again, BuildOptions(stride_m=10.0, seed=0, observer="casual"))
    assert [q.hints for q in load_dataset(again).queries("val")] == [a.hints for a, _ in pairs]
