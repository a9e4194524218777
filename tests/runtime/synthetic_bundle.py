"""A SYNTHETIC stand-in bundle for runtime tests: hand-built ONNX graphs, random descriptors, no model.

The text graph is an embedding Gather + mean over tokens (hint_tokens) + a linear map and L2 norm (d_T); the
TOA graph is a tanh of linear maps of its three inputs, scaled to 25 m. They honour the signatures of
docs/INTERFACES.md so the runtime can be tested before (and independently of) the real export.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper
from tokenizers import Tokenizer, normalizers, pre_tokenizers, processors
from tokenizers.models import WordLevel
from tokenizers.trainers import WordLevelTrainer

from export.bundle_writer import write_bundle
from maps.templates import template_manifest

CONTEXT_LENGTH = 16
HINT_DIM = 8
EMBED_DIM = 16
GRID_CELLS = 4
MAP_DIM = 6
NUM_TILES = 40
ORIGIN = (60.1699, 24.9384)


def _tokenizer_json(templates: dict) -> str:
    tok = Tokenizer(WordLevel(unk_token="[UNK]"))
    tok.normalizer = normalizers.Sequence([normalizers.NFKC(), normalizers.Lowercase()])
    splitters = [pre_tokenizers.WhitespaceSplit(), pre_tokenizers.Punctuation()]
    tok.pre_tokenizer = pre_tokenizers.Sequence(splitters)
    corpus = [templates["top_template"], templates["direction_template"], *templates["directions"]]
    corpus += [templates["none_word"], "and", *templates["classes"]]
    trainer = WordLevelTrainer(special_tokens=["[PAD]", "[UNK]", "[EOS]"], show_progress=False)
    tok.train_from_iterator(corpus, trainer=trainer)
    tok.post_processor = processors.TemplateProcessing(single="$A [EOS]", special_tokens=[("[EOS]", 2)])
    return tok.to_str()


def _model(nodes: list, inputs: list, outputs: list, weights: dict[str, np.ndarray]) -> bytes:
    inits = [numpy_helper.from_array(v.astype(v.dtype), k) for k, v in weights.items()]
    graph = helper.make_graph(nodes, "synthetic", inputs, outputs, initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model.SerializeToString()


def text_graph(vocab: int, rng: np.random.Generator) -> bytes:
    """token_ids [B,5,L] -> d_T [B,D] (unit rows), hint_tokens [B,5,H]."""
    weights = {
        "emb": rng.standard_normal((vocab, HINT_DIM)).astype(np.float32),
        "proj": rng.standard_normal((5 * HINT_DIM, EMBED_DIM)).astype(np.float32),
        "flat_shape": np.array([0, 5 * HINT_DIM], dtype=np.int64),
        "axes2": np.array([2], dtype=np.int64),
    }
    nodes = [
        helper.make_node("Gather", ["emb", "token_ids"], ["embedded"]),
        helper.make_node("ReduceMean", ["embedded", "axes2"], ["hint_tokens"], keepdims=0),
        helper.make_node("Reshape", ["hint_tokens", "flat_shape"], ["flat"]),
        helper.make_node("MatMul", ["flat", "proj"], ["raw"]),
        helper.make_node("LpNormalization", ["raw"], ["d_T"], axis=-1, p=2),
    ]
    inputs = [helper.make_tensor_value_info("token_ids", TensorProto.INT64, ["B", 5, "L"])]
    outputs = [
        helper.make_tensor_value_info("d_T", TensorProto.FLOAT, ["B", EMBED_DIM]),
        helper.make_tensor_value_info("hint_tokens", TensorProto.FLOAT, ["B", 5, HINT_DIM]),
    ]
    return _model(nodes, inputs, outputs, weights)


def toa_graph(rng: np.random.Generator) -> bytes:
    """(d_T, hint_tokens, F_O) -> offset_m [B,2] = 25 tanh(d_T A + mean(hint) B + mean(F_O) C)."""
    weights = {
        "wa": rng.standard_normal((EMBED_DIM, 2)).astype(np.float32),
        "wb": rng.standard_normal((HINT_DIM, 2)).astype(np.float32),
        "wc": rng.standard_normal((MAP_DIM, 2)).astype(np.float32),
        "axes1": np.array([1], dtype=np.int64),
        "scale": np.array(25.0, dtype=np.float32),
    }
    nodes = [
        helper.make_node("MatMul", ["d_T", "wa"], ["a"]),
        helper.make_node("ReduceMean", ["hint_tokens", "axes1"], ["hm"], keepdims=0),
        helper.make_node("MatMul", ["hm", "wb"], ["b"]),
        helper.make_node("ReduceMean", ["F_O", "axes1"], ["fm"], keepdims=0),
        helper.make_node("MatMul", ["fm", "wc"], ["c"]),
        helper.make_node("Sum", ["a", "b", "c"], ["s"]),
        helper.make_node("Tanh", ["s"], ["t"]),
        helper.make_node("Mul", ["t", "scale"], ["offset_m"]),
    ]
    inputs = [
        helper.make_tensor_value_info("d_T", TensorProto.FLOAT, ["B", EMBED_DIM]),
        helper.make_tensor_value_info("hint_tokens", TensorProto.FLOAT, ["B", 5, HINT_DIM]),
        helper.make_tensor_value_info("F_O", TensorProto.FLOAT, ["B", GRID_CELLS, MAP_DIM]),
    ]
    outputs = [helper.make_tensor_value_info("offset_m", TensorProto.FLOAT, ["B", 2])]
    return _model(nodes, inputs, outputs, weights)


def write_synthetic_bundle(path: Path, seed: int = 0) -> Path:
    """Write the synthetic bundle (deterministic for a seed) and return its path."""
    rng = np.random.default_rng(seed)
    templates = template_manifest()
    tok_json = _tokenizer_json(templates)
    vocab = Tokenizer.from_str(tok_json).get_vocab_size()
    d_o = rng.standard_normal((NUM_TILES, EMBED_DIM)).astype(np.float32)
    d_o /= np.linalg.norm(d_o, axis=1, keepdims=True)
    f_o = rng.integers(-127, 128, size=(NUM_TILES, GRID_CELLS, MAP_DIM)).astype(np.int8)
    centres = np.stack(np.meshgrid(np.arange(8) * 50.0, np.arange(5) * 50.0), -1).reshape(-1, 2) + 25.0
    fields = {
        "backbone": "synthetic-test-stand-in",
        "model_config": {"name": "synthetic"},
        "taxonomy_version": str(templates["taxonomy_version"]),
        "template_version": str(templates["version"]),
        "templates": templates,
        "tile_size_m": 50.0,
        "px_per_m": 4.0,
        "geo": {"origin_lat_deg": ORIGIN[0], "origin_lon_deg": ORIGIN[1], "projection": "enu-wgs84"},
        "metrics": {},
        "tokenizer": {"context_length": CONTEXT_LENGTH, "pad_id": 0},
    }
    arrays = {
        "d_O": d_o.astype(np.float16),
        "F_O": f_o,
        "F_O_scale": np.full(NUM_TILES, 0.01, dtype=np.float32),
        "tile_centres_xy": centres.astype(np.float64),
    }
    blobs = {"tokenizer.json": tok_json.encode(), "text.onnx": text_graph(vocab, rng)}
    blobs["toa.onnx"] = toa_graph(rng)
    write_bundle(path, fields, arrays, blobs)
    return path
