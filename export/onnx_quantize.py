"""Dynamic int8 quantization of an exported graph, MatMul/Gemm weights only.

onnxruntime's quantize_dynamic also quantizes the embedding Gather by default (DESIGN pitfall), so the op
types are named explicitly. Whether the result is good enough is judged on retrieval metrics, not on max
abs diff.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from onnxruntime.quantization import QuantType, quantize_dynamic

QUANTIZED_OPS = ("MatMul", "Gemm")


def quantize_graph(graph: bytes) -> bytes:
    """The graph with its MatMul/Gemm weights dynamically quantized to int8 (activations stay float)."""
    with tempfile.TemporaryDirectory() as tmp:
        source, target = Path(tmp) / "fp32.onnx", Path(tmp) / "int8.onnx"
        source.write_bytes(graph)
        quantize_dynamic(source, target, op_types_to_quantize=list(QUANTIZED_OPS), weight_type=QuantType.QInt8)
        return target.read_bytes()
