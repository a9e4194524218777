"""Store a graph's float32 weights as float16 when that loses nothing: half the bytes, the same arithmetic.

Each float32 initializer whose every value is exactly a float16 (the package rounds its weights to float16
before export, export.model_package.WEIGHT_DTYPE) is stored as float16 and widened back by a Cast node in front
of the graph. onnxruntime folds those Casts into float32 constants when it creates the session, so the graph
computes in float32 on exactly the original weights (outputs bit-identical; the full-fp16 graph that crashed at
ORT_ENABLE_ALL, docs DESIGN.md pitfalls, is a different thing). Initializers that are not exactly float16, or
are tiny, stay float32.
"""

from __future__ import annotations

import numpy as np
import onnx
from onnx import helper, numpy_helper

# Below this many values a Cast node costs more bytes than it saves.
MIN_VALUES = 64


def store_fp16(graph: bytes) -> bytes:
    """The graph with its float16-exact float32 initializers stored as float16 behind Cast nodes."""
    model = onnx.load_from_string(graph)
    body = model.graph
    inputs = {i.name for i in body.input}
    casts = []
    for init in body.initializer:
        if init.data_type != onnx.TensorProto.FLOAT or init.name in inputs:
            continue
        values = numpy_helper.to_array(init)
        narrow = values.astype(np.float16)
        if values.size < MIN_VALUES or not np.array_equal(narrow.astype(np.float32), values):
            continue
        name = init.name
        init.CopyFrom(numpy_helper.from_array(narrow, f"{name}__fp16"))
        casts.append(helper.make_node("Cast", [init.name], [name], to=onnx.TensorProto.FLOAT))
    nodes = [*casts, *body.node]  # the Casts come first: every later node may read their outputs
    del body.node[:]
    body.node.extend(nodes)
    return model.SerializeToString()
