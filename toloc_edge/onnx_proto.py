"""ONNX protobuf bytes without the `onnx` package: the few fields the runtime writes, and a walk over the fields
of a message, enough to build one-node scan graphs and to join the bundle's two graphs (toloc_edge.joined_graph).

Field numbers are those of onnx.proto (ModelProto, GraphProto, NodeProto, AttributeProto, TensorProto,
ValueInfoProto). Protobuf lets a message be written field by field in any order, and a repeated field is the
concatenation of its entries, which is what makes joining graphs a matter of selecting and concatenating fields.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

FLOAT = 1
UINT8 = 2
INT8 = 3
INT32 = 6
INT64 = 7
FLOAT16 = 10
_EXTERNAL = 1
_ATTRIBUTE_INT = 2
_VARINT, _FIXED64, _LENGTH, _FIXED32 = 0, 1, 2, 5
OPSET = 17
IR_VERSION = 8

# ModelProto fields
MODEL_GRAPH = 7
MODEL_OPSET = 8
# GraphProto fields
GRAPH_NODE = 1
GRAPH_NAME = 2
GRAPH_INITIALIZER = 5
GRAPH_DOC = 10
GRAPH_INPUT = 11
GRAPH_OUTPUT = 12
GRAPH_VALUE_INFO = 13
GRAPH_SPARSE_INITIALIZER = 15


def varint(value: int) -> bytes:
    """The base-128 varint encoding of a non-negative int."""
    out = bytearray()
    while True:
        byte = value & 0x7F
        value >>= 7
        if value:
            out.append(byte | 0x80)
        else:
            out.append(byte)
            return bytes(out)


def int_field(field: int, value: int) -> bytes:
    """A varint field (int64 values are written as their two's complement, as protobuf does)."""
    return varint(field << 3) + varint(value & ((1 << 64) - 1))


def message_field(field: int, payload: bytes | str) -> bytes:
    """A length-delimited field: a string, bytes or an embedded message."""
    raw = payload.encode("utf-8") if isinstance(payload, str) else payload
    return varint((field << 3) | _LENGTH) + varint(len(raw)) + raw


def _read_varint(buf: bytes | memoryview, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if pos >= len(buf) or shift > 63:
            raise ValueError("truncated or overlong varint")
        byte = buf[pos]
        pos += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, pos


def fields(buf: bytes) -> Iterator[tuple[int, bytes, bytes]]:
    """(field number, the whole encoded field, its payload: the bytes of a length-delimited field, else b"") of
    each top-level field of a message, in order; ValueError on a malformed message."""
    pos = 0
    while pos < len(buf):
        start = pos
        key, pos = _read_varint(buf, pos)
        number, wire = key >> 3, key & 7
        payload = b""
        if wire == _VARINT:
            _, pos = _read_varint(buf, pos)
        elif wire == _FIXED64:
            pos += 8
        elif wire == _FIXED32:
            pos += 4
        elif wire == _LENGTH:
            length, pos = _read_varint(buf, pos)
            payload = buf[pos : pos + length]
            pos += length
        else:
            raise ValueError(f"unsupported protobuf wire type {wire}")
        if pos > len(buf) or number == 0:
            raise ValueError("truncated protobuf message")
        yield number, buf[start:pos], payload


def value_info(name: str, elem_type: int, dims: Sequence[int | str]) -> bytes:
    """ValueInfoProto bytes of a tensor with the given element type and (int or named) dims."""
    shape = b"".join(message_field(1, int_field(1, d) if isinstance(d, int) else message_field(2, d)) for d in dims)
    tensor_type = int_field(1, elem_type) + message_field(2, shape)
    return message_field(1, name) + message_field(2, message_field(1, tensor_type))


def external_tensor(name: str, elem_type: int, dims: Sequence[int], itemsize: int) -> bytes:
    """TensorProto bytes of an initializer whose data the session gets from the caller
    (SessionOptions.add_external_initializers)."""
    nbytes = itemsize
    for d in dims:
        nbytes *= d
    entries = [("location", "in-memory"), ("offset", "0"), ("length", str(nbytes))]
    external = b"".join(message_field(13, message_field(1, k) + message_field(2, v)) for k, v in entries)
    return (
        b"".join(int_field(1, d) for d in dims)
        + int_field(2, elem_type)
        + message_field(8, name)
        + external
        + int_field(14, _EXTERNAL)
    )


def int64_tensor(name: str, values: Sequence[int]) -> bytes:
    """TensorProto bytes of a small 1-D int64 initializer stored inline."""
    raw = b"".join((v & ((1 << 64) - 1)).to_bytes(8, "little") for v in values)
    return int_field(1, len(values)) + int_field(2, INT64) + message_field(8, name) + message_field(9, raw)


def node(op: str, inputs: Sequence[str], outputs: Sequence[str], **int_attributes: int) -> bytes:
    """NodeProto bytes of one default-domain op with int attributes."""
    attributes = b"".join(
        message_field(5, message_field(1, key) + int_field(3, value) + int_field(20, _ATTRIBUTE_INT))
        for key, value in int_attributes.items()
    )
    return (
        b"".join(message_field(1, n) for n in inputs)
        + b"".join(message_field(2, n) for n in outputs)
        + message_field(4, op)
        + attributes
    )


def model(graph: bytes, opset: int = OPSET) -> bytes:
    """ModelProto bytes of a graph (GraphProto bytes) in the default domain at `opset`."""
    return (
        int_field(1, IR_VERSION)
        + message_field(MODEL_GRAPH, graph)
        + message_field(MODEL_OPSET, message_field(1, "") + int_field(2, opset))
    )
