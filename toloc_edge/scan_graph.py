"""The descriptor scans as one-node ONNX graphs (MatMul, MatMulInteger), written as protobuf bytes without `onnx`.

The database enters as an external initializer backed by the runtime's own array, so onnxruntime prepacks it once
at session creation and each query only streams the packed rows: scores float32 [B, Z] = query . rows, or int32
(u8 query - 128) . int8 rows. Only the handful of protobuf fields these graphs need are encoded here.
"""

from __future__ import annotations

FLOAT = 1
UINT8 = 2
INT8 = 3
INT32 = 6
_EXTERNAL = 1
QUERY_ZERO_POINT = 128
DB_NAME = "db_t"


def _varint(value: int) -> bytes:
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def _int(field: int, value: int) -> bytes:
    return _varint(field << 3) + _varint(value)


def _msg(field: int, payload: bytes | str) -> bytes:
    raw = payload.encode("utf-8") if isinstance(payload, str) else payload
    return _varint((field << 3) | 2) + _varint(len(raw)) + raw


def _value_info(name: str, elem_type: int, dims: list[int | str]) -> bytes:
    shape = b"".join(_msg(1, _int(1, d) if isinstance(d, int) else _msg(2, d)) for d in dims)
    tensor_type = _int(1, elem_type) + _msg(2, shape)
    return _msg(1, name) + _msg(2, _msg(1, tensor_type))


def _external_tensor(name: str, elem_type: int, dims: list[int]) -> bytes:
    nbytes = 1
    for d in dims:
        nbytes *= d
    entries = [("location", "in-memory"), ("offset", "0"), ("length", str(nbytes))]
    external = b"".join(_msg(13, _msg(1, k) + _msg(2, v)) for k, v in entries)
    return b"".join(_int(1, d) for d in dims) + _int(2, elem_type) + _msg(8, name) + external + _int(14, _EXTERNAL)


def _scan_model(op: str, inputs: tuple[str, ...], initializers: bytes, query: bytes, scores: bytes) -> bytes:
    """ModelProto bytes of the one-node graph `op`(inputs) -> `scores`, opset 13."""
    node = b"".join(_msg(1, n) for n in inputs) + _msg(2, "scores")
    graph = _msg(1, node + _msg(4, op)) + _msg(2, "scan") + initializers + _msg(11, query) + _msg(12, scores)
    opset = _msg(1, "") + _int(2, 13)
    return _int(1, 8) + _msg(7, graph) + _msg(8, opset)


def int8_scan_model(dim: int, rows: int) -> bytes:
    """ModelProto bytes: input `query_u8` uint8 [B, dim] -> `scores` int32 [B, rows] against int8 `db_t` [dim, rows]."""
    zero_point = _int(2, UINT8) + _msg(8, "query_zero_point") + _msg(9, bytes([QUERY_ZERO_POINT]))
    initializers = _msg(5, zero_point) + _msg(5, _external_tensor(DB_NAME, INT8, [dim, rows]))
    return _scan_model(
        "MatMulInteger",
        ("query_u8", DB_NAME, "query_zero_point"),
        initializers,
        _value_info("query_u8", UINT8, ["batch", dim]),
        _value_info("scores", INT32, ["batch", rows]),
    )


def fp32_scan_model(dim: int, rows: int) -> bytes:
    """ModelProto bytes: input `query` float32 [B, dim] -> `scores` float32 [B, rows] against float32 `db_t`."""
    return _scan_model(
        "MatMul",
        ("query", DB_NAME),
        _msg(5, _external_tensor(DB_NAME, FLOAT, [dim, rows])),
        _value_info("query", FLOAT, ["batch", dim]),
        _value_info("scores", FLOAT, ["batch", rows]),
    )
