"""Float16-stored weights: half the bytes, and the graph answers bit for bit as the float32 one did."""

from __future__ import annotations

import numpy as np
import onnx
from onnx import helper, numpy_helper

from export.onnx_export import session
from export.onnx_fp16 import store_fp16


def _graph(exact: np.ndarray, inexact: np.ndarray) -> bytes:
    """x [B, 64] -> (x @ exact) @ inexact, both weights initializers."""
    nodes = [helper.make_node("MatMul", ["x", "w1"], ["h"]), helper.make_node("MatMul", ["h", "w2"], ["y"])]
    graph = helper.make_graph(
        nodes,
        "g",
        [helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, ["B", 64])],
        [helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, ["B", 64])],
        [numpy_helper.from_array(exact, "w1"), numpy_helper.from_array(inexact, "w2")],
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)]).SerializeToString()


def test_fp16_exact_weights_are_stored_narrow_and_the_outputs_stay_bit_identical() -> None:
    rng = np.random.default_rng(0)
    exact = rng.standard_normal((64, 64)).astype(np.float16).astype(np.float32)
    inexact = rng.standard_normal((64, 64)).astype(np.float32) + np.float32(1e-4)
    wide = _graph(exact, inexact)
    narrow = store_fp16(wide)
    stored = {i.name: i.data_type for i in onnx.load_from_string(narrow).graph.initializer}
    assert stored == {"w1__fp16": onnx.TensorProto.FLOAT16, "w2": onnx.TensorProto.FLOAT}
    assert len(narrow) < len(wide) - 64 * 64 * 2 + 200
    x = {"x": rng.standard_normal((3, 64)).astype(np.float32)}
    (want,), (got,) = session(wide).run(None, x), session(narrow).run(None, x)
    assert np.array_equal(want, got)
