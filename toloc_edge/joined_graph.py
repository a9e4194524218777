"""The paper's path as one onnxruntime graph: text graph, descriptor scan, PQ decode of the top tile's memory, TOA.

The bundle stores the text and TOA graphs apart (batches, the search prior and tile listings need the text graph
alone). For one query the paper's path runs text -> top-1 tile -> TOA; run as three sessions with numpy between
them, a query paid three session calls and the array work between (measured here: one joined session answers in
0.79x the time). The joined graph is built here as protobuf bytes, without `onnx`: the text graph's fields, then
the scan and memory decode nodes, then the TOA graph's nodes and initializers, whose names the exporter keeps apart
(schema.GRAPH_NAMESPACES, bundle schema 2.4). Its answer equals the three sessions': the same ops on the same
arrays (d_O and the stored memory enter as external initializers backed by the runtime's arrays, not copies).
"""

from __future__ import annotations

import numpy as np

from toloc_edge import onnx_proto as pb
from toloc_edge.bundle.schema import BATCH_AXIS

TILE = "tile"  # output: the top-1 database row of each query [B] int64 (ties: the lowest row, as np.argmax)
NAME = "joined text + TOA graph"
_MEMORY = "memory"  # the TOA graph's input, made by the decode nodes
_DROP_FROM_TEXT = (pb.GRAPH_OUTPUT, pb.GRAPH_NAME, pb.GRAPH_DOC)
_KEEP_FROM_TOA = (pb.GRAPH_NODE, pb.GRAPH_INITIALIZER, pb.GRAPH_VALUE_INFO, pb.GRAPH_SPARSE_INITIALIZER)
_ELEMENT_TYPES = {np.dtype(np.float32): pb.FLOAT, np.dtype(np.uint8): pb.UINT8, np.dtype(np.int8): pb.INT8,
                  np.dtype(np.float16): pb.FLOAT16}  # fmt: skip


def _graph_fields(model: bytes) -> tuple[list[tuple[int, bytes, bytes]], bytes]:
    """(the top-level fields of the model's graph, the model's opset fields joined); ValueError if not a model."""
    graphs = [payload for number, _, payload in pb.fields(model) if number == pb.MODEL_GRAPH]
    if len(graphs) != 1:
        raise ValueError("not an ONNX model with one graph")
    opsets = b"".join(raw for number, raw, _ in pb.fields(model) if number == pb.MODEL_OPSET)
    return list(pb.fields(graphs[0])), opsets


class _Nodes:
    """GraphProto fields under construction: nodes, and initializers inline or backed by the caller's arrays."""

    def __init__(self) -> None:
        self.fields: list[bytes] = []
        self.external: dict[str, np.ndarray] = {}

    def node(self, op: str, inputs: list[str], output: str, **attributes: int) -> str:
        self.fields.append(pb.message_field(pb.GRAPH_NODE, pb.node(op, inputs, [output], **attributes)))
        return output

    def array(self, name: str, values: np.ndarray) -> str:
        """An external initializer backed by `values` (C-contiguous, one of _ELEMENT_TYPES)."""
        tensor = pb.external_tensor(name, _ELEMENT_TYPES[values.dtype], values.shape, values.dtype.itemsize)
        self.fields.append(pb.message_field(pb.GRAPH_INITIALIZER, tensor))
        self.external[name] = values
        return name

    def ints(self, name: str, values: list[int]) -> str:
        self.fields.append(pb.message_field(pb.GRAPH_INITIALIZER, pb.int64_tensor(name, values)))
        return name


def _scan_and_decode(
    db_t: np.ndarray, memory: np.ndarray, scale: np.ndarray | None, books: np.ndarray | None
) -> _Nodes:
    """d_T [B, D] -> tile [B] (the fp32 scan's top-1) -> memory [B, M, C] of that tile, decoded as
    Bundle.memory_f32 decodes it: PQ codes through the stacked codebooks, int8 times its tile's scale, or float."""
    out = _Nodes()
    scores = out.node("MatMul", ["d_T", out.array("paper/db_t", db_t)], "paper/scores")
    out.node("ArgMax", [scores], TILE, axis=1, keepdims=0)
    stored = out.node("Gather", [out.array("paper/memory", memory), TILE], "paper/tile_memory", axis=0)
    if books is not None:
        codebooks = books.shape[0] // 256
        rows = out.node("Cast", [stored], "paper/codes64", to=pb.INT64)
        rows = out.node("Add", [rows, out.ints("paper/book_starts", [j * 256 for j in range(codebooks)])], "paper/rows")
        parts = out.node("Gather", [out.array("paper/books", books), rows], "paper/parts", axis=0)
        shape = out.ints("paper/memory_shape", [-1, memory.shape[1], codebooks * books.shape[1]])
        out.node("Reshape", [parts, shape], _MEMORY)
    elif memory.dtype == np.float32:
        out.node("Identity", [stored], _MEMORY)
    elif scale is None:
        out.node("Cast", [stored], _MEMORY, to=pb.FLOAT)
    else:
        wide = out.node("Cast", [stored], "paper/wide", to=pb.FLOAT)
        tile_scale = out.node("Gather", [out.array("paper/scale", scale), TILE], "paper/tile_scale", axis=0)
        tile_scale = out.node("Reshape", [tile_scale, out.ints("paper/scale_shape", [-1, 1, 1])], "paper/scale3")
        out.node("Mul", [wide, tile_scale], _MEMORY)
    return out


def joined_model(
    text_model: bytes,
    toa_model: bytes,
    db_t: np.ndarray,
    memory: np.ndarray,
    scale: np.ndarray | None = None,
    books: np.ndarray | None = None,
) -> tuple[bytes, dict[str, np.ndarray]]:
    """(ModelProto bytes: token_ids -> d_T, hint_tokens, tile, offset_m; the arrays its external initializers
    read, for make_session's `external`).

    `db_t` float32 [D, Z] is d_O transposed; `memory` the bundle's per-tile memory as stored ([Z, M, C] float or
    int8, or [Z, M, S] uint8 PQ codes), `scale` [Z] float32 the int8 scale, `books` [S * 256, C / S] float32
    the stacked PQ codebooks. ValueError when the two graphs cannot be joined (not models, different opsets).
    """
    text_fields, text_opsets = _graph_fields(text_model)
    toa_fields, toa_opsets = _graph_fields(toa_model)
    if text_opsets != toa_opsets:
        raise ValueError("the text and TOA graphs import different opsets")
    middle = _scan_and_decode(db_t, memory, scale, books)
    tile_output = pb.message_field(pb.GRAPH_OUTPUT, pb.value_info(TILE, pb.INT64, [BATCH_AXIS]))
    graph = b"".join(
        [
            pb.message_field(pb.GRAPH_NAME, "paper_path"),
            *(raw for number, raw, _ in text_fields if number not in _DROP_FROM_TEXT),
            *middle.fields,
            *(raw for number, raw, _ in toa_fields if number in _KEEP_FROM_TOA),
            *(raw for number, raw, _ in text_fields if number == pb.GRAPH_OUTPUT),
            tile_output,
            *(raw for number, raw, _ in toa_fields if number == pb.GRAPH_OUTPUT),
        ]
    )
    header = b"".join(raw for number, raw, _ in pb.fields(text_model) if number not in (pb.MODEL_GRAPH, pb.MODEL_OPSET))
    return header + pb.message_field(pb.MODEL_GRAPH, graph) + text_opsets, middle.external
