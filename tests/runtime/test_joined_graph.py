"""The paper's path in one joined session answers as the three sessions do, for every memory storage."""

from __future__ import annotations

from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import onnx
import onnxruntime as ort
import pytest

from tests.runtime.conftest import QUERY
from toloc_edge import onnx_proto
from toloc_edge.bundle import schema
from toloc_edge.errors import BundleError
from toloc_edge.joined_graph import TILE, joined_model
from toloc_edge.runtime import Answer, Localizer
from tools.bundle_fixture import fixture_payloads, text_graph, toa_graph, write_fixture_bundle

QUERIES = (
    QUERY,
    "The pose is on top of grass. The pose is north of tree. The pose is east of building.",
    "The pose is on top of sidewalk. The pose is west of road and parking. The pose is south of bench.",
    "The pose is north of water.",
)


def _localize_seeing_the_joined_graph(localizer: Localizer, text: str, **kwargs: Any) -> tuple[Answer, bool]:
    """The answer, and whether an onnxruntime run asked for the joined graph's output TILE (not a stage time)."""
    asked: list[str] = []
    real_run = ort.InferenceSession.run

    def run(self: ort.InferenceSession, output_names: list[str] | None, *args: Any, **kw: Any) -> Any:
        asked.extend(output_names or [])
        return real_run(self, output_names, *args, **kw)

    with mock.patch.object(ort.InferenceSession, "run", run):
        answer = localizer.localize(text, **kwargs)
    return answer, TILE in asked


def _both_ways(localizer: Localizer, text: str) -> tuple[tuple[int, np.ndarray], tuple[int, np.ndarray]]:
    """(tile, offset) through the joined session and through the three sessions (asking for tiles skips it)."""
    joined, ran_joined = _localize_seeing_the_joined_graph(localizer, text, method="toa")
    apart, apart_ran_joined = _localize_seeing_the_joined_graph(localizer, text, method="toa", top_k_tiles=1)
    assert ran_joined and not apart_ran_joined
    return (joined.answer_tile, np.array(joined.offset_m)), (apart.answer_tile, np.array(apart.offset_m))


@pytest.mark.parametrize("features", ["pq", "int8", "float16", "float32"])
def test_joined_session_answers_as_the_three_sessions(tmp_path: Path, features: str) -> None:
    path = write_fixture_bundle(tmp_path / "b.tolb", num_tiles=40, features=features, seed=3)
    localizer = Localizer.open(path)
    assert localizer.joined_session_1 is not None
    tiles = set()
    for text in QUERIES:
        (tile, offset), (want_tile, want_offset) = _both_ways(localizer, text)
        assert tile == want_tile and np.allclose(offset, want_offset, atol=1e-5)
        tiles.add(tile)
    assert len(tiles) > 1  # the queries reach different tiles: the scan inside the graph is exercised


def test_joined_session_follows_a_restricted_database(tmp_path: Path) -> None:
    localizer = Localizer.open(write_fixture_bundle(tmp_path / "b.tolb", num_tiles=40, features="pq", seed=4))
    mask = np.zeros(40, dtype=bool)
    mask[::3] = True
    localizer.restrict_database(mask)
    for text in QUERIES:
        (tile, offset), (want_tile, want_offset) = _both_ways(localizer, text)
        assert tile == want_tile and np.allclose(offset, want_offset, atol=1e-5)
        assert localizer.localize(text, method="toa").answer_tile % 3 == 0


def test_bundles_before_schema_2_4_answer_through_three_sessions(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(schema, "SCHEMA_MINOR", 3)
    localizer = Localizer.open(write_fixture_bundle(tmp_path / "b.tolb", features="pq"))
    assert localizer.joined_session_1 is None
    answer, ran_joined = _localize_seeing_the_joined_graph(localizer, QUERY, method="toa")
    assert answer.answered_by == "toa" and not ran_joined


def test_graphs_whose_names_clash_are_refused_when_the_bundle_is_written(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads(features="pq")
    for name in (schema.TEXT_GRAPH, schema.TOA_GRAPH):  # the fixture's graphs with their namespaces stripped
        model = onnx.load_from_string(blobs[name])
        prefix = schema.GRAPH_NAMESPACES[name]
        for item in [*model.graph.node, *model.graph.initializer]:
            item.name = item.name.removeprefix(prefix)
        for node in model.graph.node:
            node.input[:] = [n.removeprefix(prefix) for n in node.input]
            node.output[:] = [n.removeprefix(prefix) for n in node.output]
        blobs[name] = model.SerializeToString()
    from export.bundle_writer import write_bundle

    with pytest.raises(BundleError, match="joined text \\+ TOA graph"):
        write_bundle(tmp_path / "b.tolb", fields, arrays, blobs)


def test_joined_model_refuses_graphs_of_different_opsets() -> None:
    toa = onnx.load_from_string(toa_graph(8, 6, 4, 4))
    toa.opset_import[0].version = 13
    memory = np.zeros((3, 4, 4), np.float32)
    with pytest.raises(ValueError, match="opsets"):
        joined_model(text_graph(80, 16, 8, 6), toa.SerializeToString(), np.zeros((8, 3), np.float32), memory)
    with pytest.raises(ValueError):
        joined_model(b"\x0a\xff", toa.SerializeToString(), np.zeros((8, 3), np.float32), memory)


def test_protobuf_fields_reassemble_the_message_and_refuse_truncation() -> None:
    graph = text_graph(80, 16, 8, 6)
    parts = list(onnx_proto.fields(graph))
    assert b"".join(raw for _, raw, _ in parts) == graph
    assert [number for number, _, _ in parts].count(onnx_proto.MODEL_GRAPH) == 1
    with pytest.raises(ValueError, match="truncated"):
        list(onnx_proto.fields(graph[:-3]))


def test_a_graph_that_does_not_load_on_its_own_is_refused_on_the_joined_path(tmp_path: Path) -> None:
    from export.bundle_writer import write_bundle

    fields, arrays, blobs = fixture_payloads(features="pq")
    toa = onnx.load_from_string(blobs[schema.TOA_GRAPH])
    memory = next(i for i in toa.graph.input if i.name == "memory")
    memory.name = "memory_renamed"  # its nodes still read "memory": the graph alone is invalid, the joined one not
    blobs[schema.TOA_GRAPH] = toa.SerializeToString()
    path = tmp_path / "b.tolb"
    write_bundle(path, fields, arrays, blobs, load_check=False)
    localizer = Localizer.open(path)
    for top_k_tiles in (0, 1):  # the joined session, then the three sessions
        with pytest.raises(BundleError, match=r"toa\.onnx"):
            localizer.localize(QUERY, method="toa", top_k_tiles=top_k_tiles)
