"""PQ memory storage: a bundle of codes and codebooks opens, decodes per tile, and is refused when incomplete."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from export.bundle_payload import feature_arrays
from export.bundle_writer import write_bundle
from export.memory_pq import fit_encode
from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.bundle.summary import summarize
from toloc_edge.errors import BundleError
from tools.bundle_fixture import fixture_payloads


def _few_valued_memory(tiles: int, tokens: int, width: int, subspaces: int) -> np.ndarray:
    """Memory whose sub-vectors take only 8 values per sub-space: PQ must reproduce it exactly."""
    rng = np.random.default_rng(3)
    values = rng.standard_normal((subspaces, 8, width // subspaces)).astype(np.float32)
    pick = rng.integers(0, 8, size=(tiles, tokens, subspaces))
    return values[np.arange(subspaces), pick].reshape(tiles, tokens, width)


def test_pq_codes_reproduce_memory_with_few_sub_vector_values_to_float16() -> None:
    memory = _few_valued_memory(40, 9, 8, 4)
    codes, books = fit_encode(memory, 4)
    assert codes.dtype == np.uint8 and codes.shape == (40, 9, 4) and books.shape == (4, 256, 2)
    assert books.dtype == np.float16
    np.testing.assert_array_equal(books[np.arange(4), codes].reshape(memory.shape), memory.astype(np.float16))


def test_pq_bundle_decodes_each_tile_like_its_codebooks(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads(num_tiles=30, channels=4, features="float32")
    memory = arrays.pop(s.PE_MEMORY)
    arrays[s.PE_MEMORY], arrays[s.PE_MEMORY_CODEBOOK] = fit_encode(memory, 2)
    write_bundle(tmp_path / "pq.tolb", fields, arrays, blobs)
    with open_bundle(tmp_path / "pq.tolb") as bundle:
        got = bundle.memory_f32([4, 0])
        assert bundle.memory_dims() == memory.shape[1:]
        summary = summarize(bundle)
    books, codes = arrays[s.PE_MEMORY_CODEBOOK], arrays[s.PE_MEMORY][[4, 0]]
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, books[np.arange(2), codes].reshape(2, *memory.shape[1:]))
    assert summary["channels"] == memory.shape[2] and "PQ" in summary["feature_dtype"]


def test_codes_without_codebooks_are_refused(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads(num_tiles=8, features="float32")
    arrays[s.PE_MEMORY], _ = fit_encode(arrays[s.PE_MEMORY], 2)
    with pytest.raises(BundleError, match="pe_memory_codebook"):
        write_bundle(tmp_path / "bad.tolb", fields, arrays, blobs)


@pytest.mark.parametrize(("storage", "codes_per_token"), [("pq", 8), ("pq4", 4)])
def test_each_pq_storage_writes_its_codes_per_token(storage: str, codes_per_token: int) -> None:
    memory = _few_valued_memory(30, 9, 16, codes_per_token)
    arrays = feature_arrays(memory, storage)
    assert arrays[s.PE_MEMORY].shape == (30, 9, codes_per_token)
    books = arrays[s.PE_MEMORY_CODEBOOK]
    decoded = books[np.arange(codes_per_token), arrays[s.PE_MEMORY]].reshape(memory.shape)
    np.testing.assert_array_equal(decoded, memory.astype(np.float16))
