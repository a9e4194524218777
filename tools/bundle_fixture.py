"""A tiny, complete, seeded bundle with hand-built ONNX graphs (onnx.helper, no torch), for tests and fuzzing.

The graphs have the real I/O signatures of docs/INTERFACES.md: text = mean of token embeddings per hint, a
linear map and L2 normalization; TOA = a linear map of pooled inputs, tanh, times 25 m. The tokenizer is a
word-level `tokenizers` model over the template words and class names, lower-cased.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper
from tokenizers import Tokenizer, models, normalizers, pre_tokenizers

from export.bundle_writer import quantize_features, write_bundle
from export.onnx_namespace import namespaced
from maps.taxonomy import TAXONOMY_VERSION
from maps.templates import TEMPLATES_VERSION, Listing, template_manifest
from toloc_edge.bundle.schema import DESCRIPTION_GRID, GRAPH_NAMESPACES, TEXT_GRAPH, TOA_GRAPH
from toloc_edge.grid_payload import pack_grid

_OPSET = 17
_IR_VERSION = 8


def tiny_tokenizer() -> Tokenizer:
    """Word-level tokenizer: pad 0, unknown 1, then each lower-cased word of the templates and class names."""
    manifest = template_manifest()
    text = " ".join([manifest["top_template"], manifest["direction_template"], *manifest["directions"]])  # type: ignore[list-item]
    words = sorted(set(" ".join([text, *manifest["classes"], "none and"]).lower().replace(".", " ").split()))  # type: ignore[list-item]
    vocab = {"[PAD]": 0, "[UNK]": 1, **{w: i + 2 for i, w in enumerate(w for w in words if "{" not in w)}}
    tok = Tokenizer(models.WordLevel(vocab=vocab, unk_token="[UNK]"))
    tok.normalizer = normalizers.Lowercase()
    tok.pre_tokenizer = pre_tokenizers.Whitespace()
    return tok


def _model(nodes: list, inputs: list, outputs: list, inits: list, graph_name: str) -> bytes:
    """The model's bytes, its inner names under the bundle's namespace for `graph_name`, as the exporter's."""
    graph = helper.make_graph(nodes, "g", inputs, outputs, initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", _OPSET)])
    model.ir_version = _IR_VERSION
    onnx.checker.check_model(model)
    return namespaced(model.SerializeToString(), GRAPH_NAMESPACES[graph_name])


def text_graph(vocab: int, context: int, dim: int, hidden: int, seed: int = 0) -> bytes:
    """token_ids int64 [B, 5, L] -> d_T [B, D] (unit norm), hint_tokens [B, 5, H]."""
    rng = np.random.default_rng(seed)
    emb = numpy_helper.from_array(rng.standard_normal((vocab, hidden)).astype(np.float32), "emb")
    proj = numpy_helper.from_array(rng.standard_normal((5 * hidden, dim)).astype(np.float32), "proj")
    flat = numpy_helper.from_array(np.array([0, 5 * hidden], dtype=np.int64), "flat")
    nodes = [
        helper.make_node("Gather", ["emb", "token_ids"], ["e"]),
        helper.make_node("ReduceMean", ["e"], ["hint_tokens"], axes=[2], keepdims=0),
        helper.make_node("Reshape", ["hint_tokens", "flat"], ["h"]),
        helper.make_node("MatMul", ["h", "proj"], ["z"]),
        helper.make_node("LpNormalization", ["z"], ["d_T"], axis=1, p=2),
    ]
    inputs = [helper.make_tensor_value_info("token_ids", TensorProto.INT64, ["batch", 5, context])]
    outputs = [
        helper.make_tensor_value_info("d_T", TensorProto.FLOAT, ["batch", dim]),
        helper.make_tensor_value_info("hint_tokens", TensorProto.FLOAT, ["batch", 5, hidden]),
    ]
    return _model(nodes, inputs, outputs, [emb, proj, flat], TEXT_GRAPH)


def toa_graph(dim: int, hidden: int, patches: int, channels: int, seed: int = 1) -> bytes:
    """d_T [B, D], hint_tokens [B, 5, H], memory [B, Q*Q, C] -> offset_m [B, 2] in (-25, 25) metres."""
    rng = np.random.default_rng(seed)
    weight = rng.standard_normal((dim + hidden + channels, 2)).astype(np.float32) * 0.5
    inits = [
        numpy_helper.from_array(weight, "w"),
        numpy_helper.from_array(np.array(25.0, np.float32), "half"),
    ]
    nodes = [
        helper.make_node("ReduceMean", ["hint_tokens"], ["h"], axes=[1], keepdims=0),
        helper.make_node("ReduceMean", ["memory"], ["f"], axes=[1], keepdims=0),
        helper.make_node("Concat", ["d_T", "h", "f"], ["x"], axis=1),
        helper.make_node("MatMul", ["x", "w"], ["y"]),
        helper.make_node("Tanh", ["y"], ["t"]),
        helper.make_node("Mul", ["t", "half"], ["offset_m"]),
    ]
    inputs = [
        helper.make_tensor_value_info("d_T", TensorProto.FLOAT, ["batch", dim]),
        helper.make_tensor_value_info("hint_tokens", TensorProto.FLOAT, ["batch", 5, hidden]),
        helper.make_tensor_value_info("memory", TensorProto.FLOAT, ["batch", patches, channels]),
    ]
    outputs = [helper.make_tensor_value_info("offset_m", TensorProto.FLOAT, ["batch", 2])]
    return _model(nodes, inputs, outputs, inits, TOA_GRAPH)


def fixture_payloads(
    num_tiles: int = 6,
    dim: int = 8,
    q: int = 2,
    channels: int = 4,
    hidden: int = 6,
    context: int = 16,
    features: str = "int8",
    seed: int = 0,
    grid_m: float = 0.0,
    listing: str = "all",
) -> tuple[dict, dict[str, np.ndarray], dict[str, bytes]]:
    """Manifest fields, arrays and blobs of a tiny bundle: what write_bundle takes, ready to tamper with.

    `features`: the PE memory's storage, "int8", "pq", "float16" or "float32". `listing` is the templates'
    listing protocol; grid_m > 0 adds a description grid of random class lists at
    that spacing over the tiles (for re-ranking).
    """
    rng = np.random.default_rng(seed)
    tok = tiny_tokenizer()
    d_o = rng.standard_normal((num_tiles, dim)).astype(np.float32)
    d_o /= np.linalg.norm(d_o, axis=1, keepdims=True)
    memory = rng.standard_normal((num_tiles, q * q, channels)).astype(np.float32)
    centres = np.stack([np.arange(num_tiles) * 50.0 + 25.0, np.full(num_tiles, 25.0)], axis=1)
    arrays: dict[str, np.ndarray] = {"d_O": d_o, "tile_centres_xy": centres}
    if features == "int8":
        arrays["pe_memory"], arrays["pe_memory_scale"] = quantize_features(memory)
    elif features == "pq":  # random codes into two random codebooks of C / 2 values
        arrays["pe_memory"] = rng.integers(0, 256, size=(num_tiles, q * q, 2), dtype=np.uint8)
        arrays["pe_memory_codebook"] = rng.standard_normal((2, 256, channels // 2)).astype(np.float16)
    else:
        arrays["pe_memory"] = memory.astype(np.float16 if features == "float16" else np.float32)
    blobs = {
        "tokenizer.json": tok.to_str().encode(),
        "text.onnx": text_graph(tok.get_vocab_size(), context, dim, hidden, seed),
        "toa.onnx": toa_graph(dim, hidden, q * q, channels, seed + 1),
    }
    fields = {
        "backbone": "fixture-linear",
        "model_config": {"dim": dim, "hidden": hidden, "q": q, "channels": channels},
        "taxonomy_version": TAXONOMY_VERSION,
        "template_version": TEMPLATES_VERSION,
        "templates": template_manifest(Listing.parse(listing)),
        "tile_size_m": 50,
        "px_per_m": 4,
        "geo": {"origin_lat_deg": 60.1699, "origin_lon_deg": 24.9384, "projection": "enu-wgs84"},
        "metrics": {},
        "tokenizer": {"context_length": context, "pad_id": 0},
    }
    if grid_m > 0:
        blobs[DESCRIPTION_GRID], fields["description_grid"] = _description_grid(rng, num_tiles, grid_m)
    return fields, arrays, blobs


def _description_grid(rng: np.random.Generator, num_tiles: int, grid_m: float) -> tuple[bytes, dict]:
    """A grid of random class lists over the fixture's row of 50 m tiles, as the bundle stores it."""
    rows, cols, slots = round(50 / grid_m), round(50 * num_tiles / grid_m), 3
    classes = len(template_manifest()["classes"])  # type: ignore[arg-type]
    lists = rng.integers(0, classes + 1, size=(12, slots), dtype=np.uint8)
    lists = np.ascontiguousarray(np.sort(lists, axis=1)[:, ::-1])  # named classes first, as hints list them
    descriptions = rng.integers(0, len(lists), size=(20, 5))
    cells = rng.integers(-1, len(descriptions), size=(rows, cols))
    return pack_grid(lists, descriptions, cells, 0.0, 50.0, grid_m)


def write_fixture_bundle(path: str | os.PathLike[str], **kwargs: object) -> Path:
    """Write the tiny bundle of fixture_payloads(**kwargs) to `path`."""
    fields, arrays, blobs = fixture_payloads(**kwargs)  # type: ignore[arg-type]
    write_bundle(path, fields, arrays, blobs)
    return Path(path)
