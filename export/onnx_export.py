"""Export the text and TOA graphs to ONNX (fp32 arithmetic, dynamic batch) and check each against torch before use.

TorchScript exporter (dynamo=False) with the fused MHA fast path off, an example batch of 2 (a batch of 1 can
freeze the batch axis), and every graph compared with the training-form torch model at batch 1, 3 and 8 (max
abs diff < 1e-4). What is exported is the inference form (export.model.text_inference): the text tower runs
its last block on the pooled row only and, given the template's fixed prefix ids, skips the prefix rows; the
TOA graph is the per-query part of the head (`pe_decode`, the text folded into the cross-attention weights:
export.model.toa_inference) over the per-tile `pe_memory` that the bundle stores. The parity check runs the
whole TOA chain against `model.toa` on F_O. The map tower graph
(`export_map_tower`, shipped with the model for the torch-free `bundle build`) maps the histogram tower input
(export.tower_input, numpy) to d_O and the per-tile PE memory, checked against torch from the uint8 tiles.
Every graph is then stored with its float16-exact weights as float16 (export.onnx_fp16), refused unless it
answers the parity inputs bit-identically to the float32 graph. The text and TOA graphs name everything inside
them under their own prefix (GRAPH_NAMESPACES) and keep only their inputs and outputs unprefixed, so the runtime
can join them into one session for the paper's path (export.onnx_namespace).
"""

from __future__ import annotations

import io
import warnings
from collections.abc import Sequence

import numpy as np
import onnxruntime as ort
import torch
from torch import nn

from export.configs import CHANNEL_CLASS_COUNTS
from export.model import TOLocModel
from export.model.text import N_HINTS
from export.model.text_inference import InferenceTextEncoder
from export.model.toa_inference import FoldedToaDecode
from export.onnx_fp16 import store_fp16
from export.onnx_namespace import namespaced
from export.tower_input import histogram_batch
from toloc_edge.bundle.schema import BATCH_AXIS, GRAPH_NAMESPACES, TEXT_GRAPH, TOA_GRAPH

OPSET = 17
EXAMPLE_BATCH = 2
PARITY_BATCHES = (1, 3, 8)
PARITY_TOLERANCE = 1e-4


class ExportError(RuntimeError):
    """A graph failed to export or disagrees with torch beyond the tolerance."""


class _ToaGraph(nn.Module):
    def __init__(self, model: TOLocModel) -> None:
        super().__init__()
        self.model = model
        self.folded = None if model.toa_head is None else FoldedToaDecode(model.toa_head)

    def forward(self, d_t: torch.Tensor, hint_tokens: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
        if self.folded is not None:
            return self.folded(d_t, hint_tokens, memory)
        return self.model.pe_decode(d_t, hint_tokens, memory)


class _MapTowerGraph(nn.Module):
    def __init__(self, model: TOLocModel) -> None:
        super().__init__()
        self.model = model

    def forward(self, tower_input: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f_o = self.model.map.encode_input(tower_input)
        return self.model.pooling(f_o), self.model.pe_memory(f_o)


def example_tiles(rng: np.random.Generator, batch: int, side_px: int = 200, block_px: int = 10) -> np.ndarray:
    """uint8 class-raster tiles [B, 3, S, S] made of random blocks, each channel within its class range."""
    blocks = side_px // block_px
    channels = [rng.integers(0, n, size=(batch, blocks, blocks)) for n in CHANNEL_CLASS_COUNTS]
    coarse = np.stack(channels, axis=1).astype(np.uint8)
    return coarse.repeat(block_px, axis=2).repeat(block_px, axis=3)


def map_tower_parity(model: TOLocModel, graph: bytes, tiles_uint8: np.ndarray) -> float:
    """Max abs diff of (d_O, pe_memory) between the map tower graph on the numpy tower input and torch on the
    uint8 tiles."""
    with torch.no_grad():
        d_o, f_o = model.encode_map(torch.from_numpy(tiles_uint8))
        want = (d_o, model.pe_memory(f_o))
    feeds = {"tower_input": histogram_batch(tiles_uint8, model.cfg.histogram_pool_px)}
    return _max_diff(session(graph).run(["d_O", "pe_memory"], feeds), want)


def export_map_tower(model: TOLocModel, seed: int = 0) -> tuple[bytes, dict[int, float]]:
    """The map tower graph (tower_input -> d_O, pe_memory) as ONNX bytes and its max abs diff vs torch per
    batch; ExportError past tolerance. Histogram-input models only: the rgb input has no numpy twin here."""
    if model.cfg.map_input != "histogram":
        raise ExportError("only map_input='histogram' models export a map tower graph")
    model.eval()
    rng = np.random.default_rng(seed)
    example = torch.from_numpy(histogram_batch(example_tiles(rng, EXAMPLE_BATCH), model.cfg.histogram_pool_px))
    graph = _export(_MapTowerGraph(model), (example,), ["tower_input"], ["d_O", "pe_memory"])
    diffs = {batch: map_tower_parity(model, graph, example_tiles(rng, batch)) for batch in PARITY_BATCHES}
    worst = max(diffs.values())
    if not worst < PARITY_TOLERANCE:
        raise ExportError(f"map_tower.onnx differs from torch by {worst:.2e} (tolerance {PARITY_TOLERANCE:.0e})")
    feeds = {"tower_input": histogram_batch(example_tiles(rng, PARITY_BATCHES[-1]), model.cfg.histogram_pool_px)}
    return narrowed(graph, "map_tower.onnx", feeds), diffs


def example_token_ids(
    rng: np.random.Generator,
    batch: int,
    length: int,
    vocab: int,
    pad_id: int,
    eos_id: int,
    prefix_ids: np.ndarray | None = None,
) -> torch.Tensor:
    """Hint-shaped ids [B, 5, L]: slot p's prefix_ids[p] (if given), ordinary tokens up to position 1..L-1,
    then [EOS], then padding."""
    ids = np.full((batch, N_HINTS, length), pad_id, dtype=np.int64)
    specials = {pad_id, eos_id}
    ordinary = np.array([t for t in range(vocab) if t not in specials])
    prefix = 0 if prefix_ids is None else prefix_ids.shape[1]
    for slot in range(N_HINTS):
        for row in ids[:, slot]:
            n = int(rng.integers(prefix + 1, length))
            row[:n] = rng.choice(ordinary, size=n)
            if prefix_ids is not None:
                row[:prefix] = prefix_ids[slot]
            row[n] = eos_id
    return torch.from_numpy(ids)


def example_toa_inputs(
    model: TOLocModel, rng: np.random.Generator, token_ids: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(d_T, hint_tokens, F_O) for a batch: text from the model, F_O of random feature magnitude."""
    with torch.no_grad():
        d_t, hints = model.encode_text(token_ids)
    cfg = model.cfg
    shape = (token_ids.shape[0], cfg.f_o_grid * cfg.f_o_grid, cfg.map_token_dim)
    return d_t, hints, torch.from_numpy(rng.standard_normal(shape).astype(np.float32))


def _export(
    module: nn.Module, args: tuple, inputs: list[str], outputs: list[str], extra_axes: dict | None = None
) -> bytes:
    axes: dict[str, dict[int, str]] = {name: {0: BATCH_AXIS} for name in [*inputs, *outputs]}
    for name, more in (extra_axes or {}).items():
        axes[name].update(more)
    buffer = io.BytesIO()
    previous = torch.backends.mha.get_fastpath_enabled()
    torch.backends.mha.set_fastpath_enabled(False)
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                module,
                args,
                buffer,
                input_names=inputs,
                output_names=outputs,
                dynamic_axes=axes,
                opset_version=OPSET,
                dynamo=False,
                do_constant_folding=True,
            )
    except Exception as exc:
        raise ExportError(f"ONNX export of {type(module).__name__} failed: {exc}") from exc
    finally:
        torch.backends.mha.set_fastpath_enabled(previous)
    return buffer.getvalue()


def session(graph: bytes, threads: int = 1) -> ort.InferenceSession:
    """A CPU onnxruntime session as the runtime opens it."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    return ort.InferenceSession(graph, sess_options=options, providers=["CPUExecutionProvider"])


def narrowed(graph: bytes, name: str, feeds: dict[str, np.ndarray]) -> bytes:
    """The graph with float16-stored weights (export.onnx_fp16); ExportError unless it answers `feeds` exactly
    as the float32 graph does."""
    narrow = store_fp16(graph)
    wide_out, narrow_out = session(graph).run(None, feeds), session(narrow).run(None, feeds)
    if not all(np.array_equal(a, b) for a, b in zip(wide_out, narrow_out, strict=True)):
        raise ExportError(f"{name} with float16-stored weights does not reproduce the float32 graph bit for bit")
    return narrow


def _max_diff(got: Sequence[np.ndarray], want: Sequence[torch.Tensor]) -> float:
    return max(float(np.abs(g - w.numpy()).max()) for g, w in zip(got, want, strict=True))


def text_parity(model: TOLocModel, graph: bytes, token_ids: torch.Tensor) -> float:
    """Max abs diff of (d_T, hint_tokens) between the text graph and torch on these ids."""
    with torch.no_grad():
        want = model.encode_text(token_ids)
    got = session(graph).run(["d_T", "hint_tokens"], {"token_ids": token_ids.numpy()})
    return _max_diff(got, want)


def toa_parity(model: TOLocModel, graph: bytes, inputs: tuple[torch.Tensor, ...]) -> float:
    """Max abs diff of offset_m between the TOA graph on torch's pe_memory(F_O) and torch's model.toa(F_O)."""
    with torch.no_grad():
        want = model.toa(*inputs)
    d_t, hint_tokens, f_o = inputs
    with torch.no_grad():
        memory = model.pe_memory(f_o)
    feeds = {"d_T": d_t.numpy(), "hint_tokens": hint_tokens.numpy(), "memory": memory.numpy()}
    got = session(graph).run(["offset_m"], feeds)
    return _max_diff(got, [want])


def export_graphs(
    model: TOLocModel, vocab: int, pad_id: int, eos_id: int, seed: int = 0, prefix_ids: np.ndarray | None = None
) -> tuple[dict[str, bytes], dict[str, dict[int, float]]]:
    """Both graphs as ONNX bytes and their max abs diff vs torch per batch; ExportError past tolerance.

    prefix_ids [5, P] (export.text_prefix) makes the text graph skip the rows every hint of a slot shares; the
    graph is then valid only for ids that start with them, and parity is checked on such ids.
    """
    if model.cfg.text_fusion != "hints":
        raise ExportError("only text_fusion='hints' models export: the text graph takes [B, 5, L]")
    model.eval()
    rng = np.random.default_rng(seed)
    length = model.cfg.context_length
    short = max(2 + (0 if prefix_ids is None else prefix_ids.shape[1]), length // 2)
    ids = example_token_ids(rng, EXAMPLE_BATCH, length, vocab, pad_id, eos_id, prefix_ids)
    # L is dynamic too: a causal tower pooled at EOS ignores trailing padding, so the runtime may cut the ids to
    # the longest hint of its batch (text graph 1.71 -> 1.42 ms p50 on the trained tiny model here).
    prefix = None if prefix_ids is None else torch.from_numpy(prefix_ids)
    text_graph = InferenceTextEncoder(model.text, prefix).eval()
    text = _export(text_graph, (ids,), ["token_ids"], ["d_T", "hint_tokens"], {"token_ids": {2: "L"}})
    d_t, hint_tokens, f_o = example_toa_inputs(model, rng, ids)
    with torch.no_grad():
        toa_args = (d_t, hint_tokens, model.pe_memory(f_o))
    toa = _export(_ToaGraph(model), toa_args, ["d_T", "hint_tokens", "memory"], ["offset_m"])
    diffs: dict[str, dict[int, float]] = {"text.onnx": {}, "toa.onnx": {}}
    for batch in PARITY_BATCHES:
        ids = example_token_ids(rng, batch, length, vocab, pad_id, eos_id, prefix_ids)
        shorter = example_token_ids(rng, batch, short, vocab, pad_id, eos_id, prefix_ids)
        diffs["text.onnx"][batch] = max(text_parity(model, text, ids), text_parity(model, text, shorter))
        diffs["toa.onnx"][batch] = toa_parity(model, toa, example_toa_inputs(model, rng, ids))
    for name, per_batch in diffs.items():
        worst = max(per_batch.values())
        if not worst < PARITY_TOLERANCE:
            raise ExportError(f"{name} differs from torch by {worst:.2e} (tolerance {PARITY_TOLERANCE:.0e})")
    d_t, hint_tokens, f_o = example_toa_inputs(model, rng, ids)
    with torch.no_grad():
        memory = model.pe_memory(f_o).numpy()
    toa_feeds = {"d_T": d_t.numpy(), "hint_tokens": hint_tokens.numpy(), "memory": memory}
    graphs = {
        TEXT_GRAPH: narrowed(text, TEXT_GRAPH, {"token_ids": ids.numpy()}),
        TOA_GRAPH: narrowed(toa, TOA_GRAPH, toa_feeds),
    }
    return {name: namespaced(graph, GRAPH_NAMESPACES[name]) for name, graph in graphs.items()}, diffs
