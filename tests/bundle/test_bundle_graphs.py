"""`check_graphs` names what is off in any graph signature that does not fit the manifest.

Bundles here are written without the writer's load check (`load_check=False`), which runs check_graphs and the
runtime's own session checks: each refusal below is check_graphs' own. That it accepts the interface's graphs
every writer call checks.
"""

from __future__ import annotations

from pathlib import Path

import onnx
import pytest

from export.bundle_writer import write_bundle
from toloc_edge.bundle.graphs import check_graphs
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.errors import BundleError
from tools.bundle_fixture import fixture_payloads, text_graph


def _check(tmp_path: Path, **blobs: bytes) -> None:
    fields, arrays, base = fixture_payloads()
    base.update({k.replace("_", "."): v for k, v in blobs.items()})
    write_bundle(tmp_path / "g.tolb", fields, arrays, base, load_check=False)
    with open_bundle(tmp_path / "g.tolb") as bundle:
        check_graphs(bundle)


def test_swapped_graphs_are_refused(tmp_path: Path) -> None:
    _, _, blobs = fixture_payloads()
    with pytest.raises(BundleError, match="inputs"):
        _check(tmp_path, text_onnx=blobs["toa.onnx"], toa_onnx=blobs["text.onnx"])


def test_text_graph_of_another_context_length_is_refused(tmp_path: Path) -> None:
    with pytest.raises(BundleError, match="axis 2 is 17, manifest says 16"):
        _check(tmp_path, text_onnx=text_graph(80, 17, 8, 6))


def test_text_graph_with_a_frozen_batch_axis_is_refused(tmp_path: Path) -> None:
    model = onnx.load_from_string(text_graph(80, 16, 8, 6))
    model.graph.input[0].type.tensor_type.shape.dim[0].dim_value = 2
    with pytest.raises(BundleError, match="fixed batch axis"):
        _check(tmp_path, text_onnx=model.SerializeToString())


def test_bytes_that_are_no_graph_are_refused(tmp_path: Path) -> None:
    with pytest.raises(BundleError, match="does not load in onnxruntime"):
        _check(tmp_path, toa_onnx=b"\x08\x07 not a protobuf")


def test_graph_with_undecodable_names_is_refused_not_crashed(tmp_path: Path) -> None:
    graph = text_graph(80, 16, 8, 6).replace(b"token_ids", b"\xff\xfeken_ids")
    with pytest.raises(BundleError, match=r"graph 'text\.onnx' has unreadable"):
        _check(tmp_path, text_onnx=graph)
