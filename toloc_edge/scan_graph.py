"""The descriptor scans as one-node ONNX graphs (MatMul, MatMulInteger), written as protobuf bytes without `onnx`.

The database enters as an external initializer backed by the runtime's own array, so onnxruntime prepacks it once
at session creation and each query only streams the packed rows: scores float32 [B, Z] = query . rows, or int32
(u8 query - 128) . int8 rows.
"""

from __future__ import annotations

from toloc_edge import onnx_proto as pb

QUERY_ZERO_POINT = 128
DB_NAME = "db_t"
_SCAN_OPSET = 13


def _scan_model(op: str, inputs: tuple[str, ...], initializers: bytes, query: bytes, scores: bytes) -> bytes:
    """ModelProto bytes of the one-node graph `op`(inputs) -> `scores`."""
    graph = (
        pb.message_field(pb.GRAPH_NODE, pb.node(op, inputs, ["scores"]))
        + pb.message_field(pb.GRAPH_NAME, "scan")
        + initializers
        + pb.message_field(pb.GRAPH_INPUT, query)
        + pb.message_field(pb.GRAPH_OUTPUT, scores)
    )
    return pb.model(graph, _SCAN_OPSET)


def int8_scan_model(dim: int, rows: int) -> bytes:
    """ModelProto bytes: input `query_u8` uint8 [B, dim] -> `scores` int32 [B, rows] against int8 `db_t` [dim, rows]."""
    zero_point = (
        pb.int_field(2, pb.UINT8)
        + pb.message_field(8, "query_zero_point")
        + pb.message_field(9, bytes([QUERY_ZERO_POINT]))
    )
    initializers = pb.message_field(pb.GRAPH_INITIALIZER, zero_point) + pb.message_field(
        pb.GRAPH_INITIALIZER, pb.external_tensor(DB_NAME, pb.INT8, [dim, rows], 1)
    )
    return _scan_model(
        "MatMulInteger",
        ("query_u8", DB_NAME, "query_zero_point"),
        initializers,
        pb.value_info("query_u8", pb.UINT8, ["batch", dim]),
        pb.value_info("scores", pb.INT32, ["batch", rows]),
    )


def fp32_scan_model(dim: int, rows: int) -> bytes:
    """ModelProto bytes: input `query` float32 [B, dim] -> `scores` float32 [B, rows] against float32 `db_t`."""
    return _scan_model(
        "MatMul",
        ("query", DB_NAME),
        pb.message_field(pb.GRAPH_INITIALIZER, pb.external_tensor(DB_NAME, pb.FLOAT, [dim, rows], 4)),
        pb.value_info("query", pb.FLOAT, ["batch", dim]),
        pb.value_info("scores", pb.FLOAT, ["batch", rows]),
    )
