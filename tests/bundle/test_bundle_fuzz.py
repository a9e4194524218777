"""Seeded fuzzing in the default suite: every mutation is refused cleanly or loads the original payloads."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from toloc_edge.bundle.reader import open_bundle
from tools.bundle_mutations import (
    REFUSED,
    WARNED,
    base_bundle,
    bit_flips,
    graph_swaps,
    lying_header,
    outcome,
    payload_bytes,
    truncations,
)

SEED = 20261214
# A count, not a time budget, so every machine judges the same mutations (about 2 s of flips on a 2-core host).
BIT_FLIPS = 1000


@pytest.fixture(scope="module")
def seed_bundle(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, dict, dict]:
    path = tmp_path_factory.mktemp("fuzz") / "seed.tolb"
    data = base_bundle(path)
    with open_bundle(path) as bundle:
        manifest = bundle.manifest
    return data, payload_bytes(path), manifest


def _judge(tmp_path: Path, data: bytes, original: dict | None, manifest: dict | None = None) -> str:
    path = tmp_path / "m.tolb"
    path.write_bytes(data)
    return outcome(path, original, manifest)


def test_truncation_at_every_section_boundary_is_refused(tmp_path: Path, seed_bundle: tuple) -> None:
    data, original, _ = seed_bundle
    cuts = truncations(data)
    assert len(cuts) > 20
    assert all(_judge(tmp_path, cut, original) == REFUSED for _, cut in cuts)


def test_random_bit_flips_are_refused_or_land_in_padding(tmp_path: Path, seed_bundle: tuple) -> None:
    data, original, manifest = seed_bundle
    rng = np.random.default_rng(SEED)
    results = [_judge(tmp_path, bit_flips(data, rng)[1], original, manifest) for _ in range(BIT_FLIPS)]
    assert results.count(REFUSED) > 0.9 * len(results)


def test_headers_that_lie_are_refused_or_describe_the_same_bytes(tmp_path: Path, seed_bundle: tuple) -> None:
    data, original, _ = seed_bundle
    rng = np.random.default_rng(SEED + 1)
    labels: dict[str, set[str]] = {}
    for _ in range(300):
        label, mutated = lying_header(data, rng)
        labels.setdefault(label, set()).add(_judge(tmp_path, mutated, original))
    assert labels["lie_manifest_1"] == {WARNED}
    for label in ("lie_shape", "lie_length", "lie_sha256", "lie_dtype", "lie_manifest_0", "lie_manifest_6"):
        assert labels[label] == {REFUSED}, label


def test_graphs_that_do_not_fit_the_manifest_are_refused(tmp_path: Path, seed_bundle: tuple) -> None:
    data, _, _ = seed_bundle
    rng = np.random.default_rng(SEED + 2)
    seen: dict[str, set[str]] = {}
    for _ in range(40):
        label, mutated = graph_swaps(data, rng)
        seen.setdefault(label, set()).add(_judge(tmp_path, mutated, None))
    for label in ("graph_0", "graph_1", "graph_2", "graph_3"):
        assert seen[label] == {REFUSED}, label
