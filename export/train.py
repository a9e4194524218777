"""Two-stage training (paper 4.3): stage 1 PR only (symmetric InfoNCE), stage 2 PR + PE jointly (masked L1).

Adam; per stage a linear warmup then cosine decay to 5% of the peak rate. Seeded (the epoch's permutation is drawn
from seed and epoch, so `--resume` continues the same sequence), one checkpoint after every epoch.
"""

from __future__ import annotations

import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional
from tqdm import tqdm

from export.checkpoint import build_model, model_from_checkpoint, read_checkpoint, save_checkpoint
from export.configs import ModelConfig, get_config
from export.evaluate import encode_database, evaluate
from export.model import TOLocModel
from export.model.pretrained import load_open_clip_weights
from export.tokenizer import HintTokenizer, train_wordlevel
from export.tokenizer_clip import clip_bpe_tokenizer_json
from export.train_data import QuerySet, TileInputs, load_queries
from maps.dataset import load_dataset
from maps.taxonomy import ALL_CLASSES


@dataclass
class TrainOptions:
    """Everything `toloc-edge train` can set."""

    data_dir: Path
    out_dir: Path
    config: str = "tiny"
    overrides: dict[str, Any] = field(default_factory=dict)
    epochs_pr: int = 20
    epochs_joint: int = 20
    batch_size: int = 64
    lr: float = 5e-4
    warmup_steps: int = 100
    epsilon_m: float = 25.0
    pe_weight: float = 1.0
    seed: int = 0
    val_queries: int = 1000
    steps_per_epoch: int = 0  # 0: every batch of the split; else a cap, for short baseline runs and tests
    pretrained: Path | None = None
    init_from: Path | None = None  # start from this checkpoint's weights, tokenizer and config (+ overrides)
    resume: bool = False
    threads: int = 2


def pr_loss(logits: torch.Tensor, tile_ids: torch.Tensor) -> torch.Tensor:
    """Symmetric InfoNCE; other queries of the same tile are left out of the negatives (not false negatives)."""
    same_tile = tile_ids[:, None] == tile_ids[None, :]
    duplicates = same_tile & ~torch.eye(len(tile_ids), dtype=torch.bool)
    logits = logits.masked_fill(duplicates, float("-inf"))
    target = torch.arange(len(tile_ids))
    return functional.cross_entropy(logits, target) + functional.cross_entropy(logits.T, target)


def pe_loss(
    model: TOLocModel,
    d_t: torch.Tensor,
    hint_tokens: torch.Tensor,
    f_o: torch.Tensor,
    logits: torch.Tensor,
    tile_centres_xy: torch.Tensor,
    positions_xy: torch.Tensor,
    epsilon_m: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Paper eq. (L_PE): L1 of (top-1 tile centre + offset - position), averaged over valid queries.

    The top-1 tile of query k is the batch tile with the highest similarity to its text (the batch is the
    database during training). I_k = 1 when ||centre_top1 - position||_1 < epsilon. Returns (loss, valid share).
    """
    top1 = logits.detach().argmax(dim=1)
    centres = tile_centres_xy[top1]
    valid = ((centres - positions_xy).abs().sum(dim=1) < epsilon_m).float()
    predicted = centres + model.toa(d_t, hint_tokens, f_o[top1])
    per_query = (predicted - positions_xy).abs().sum(dim=1)
    return (per_query * valid).sum() / valid.sum().clamp(min=1.0), valid.mean()


def lr_factor(step: int, total_steps: int, warmup_steps: int) -> float:
    """Linear warmup, then cosine decay to 5% of the peak."""
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    progress = min(1.0, (step - warmup_steps) / max(1, total_steps - warmup_steps))
    return 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * progress))


def stage_steps_per_epoch(n_queries: int, options: TrainOptions) -> int:
    """Optimizer steps in one epoch: full batches of the shuffled split, capped by options.steps_per_epoch."""
    full = n_queries // options.batch_size
    return min(full, options.steps_per_epoch) if options.steps_per_epoch > 0 else full


def _tokenizer_for(cfg: ModelConfig, dataset: object) -> str:
    length = cfg.paragraph_context_length if cfg.text_fusion == "paragraph" else cfg.context_length
    if cfg.tokenizer == "clip_bpe":
        return clip_bpe_tokenizer_json(length)
    corpus = (sentence for record in dataset.queries("train") for sentence in record.hints)
    return train_wordlevel(corpus, length, extra_words=ALL_CLASSES)


def _run_epoch(
    model: TOLocModel,
    optimizer: torch.optim.Optimizer,
    tiles: TileInputs,
    queries: QuerySet,
    options: TrainOptions,
    joint: bool,
    epoch: int,
    step_offset: int,
    stage_steps: int,
) -> dict[str, float]:
    model.train()
    order = np.random.default_rng(options.seed * 100_003 + epoch).permutation(len(queries))
    n_batches = stage_steps_per_epoch(len(queries), options)
    rows = tiles.rows(queries.tile_ids)
    centres = torch.from_numpy(queries.tile_centres_xy).float()
    positions = torch.from_numpy(queries.positions_xy).float()
    totals = {"loss_pr": 0.0, "loss_pe": 0.0, "valid_share": 0.0}
    bar = tqdm(range(n_batches), desc=f"epoch {epoch + 1} {'joint' if joint else 'pr'}", leave=False)
    for b in bar:
        idx = order[b * options.batch_size : (b + 1) * options.batch_size]
        for group in optimizer.param_groups:
            group["lr"] = options.lr * lr_factor(step_offset + b, stage_steps, options.warmup_steps)
        d_t, hint_tokens = model.text(queries.token_ids[idx], dedup=True)
        f_o = model.map.encode_input(tiles.batch(rows[idx]))
        logits = model.similarity_logits(d_t, model.pooling(f_o))
        loss = pr_loss(logits, torch.from_numpy(queries.tile_ids[idx]))
        totals["loss_pr"] += loss.item()
        if joint:
            l_pe, valid = pe_loss(model, d_t, hint_tokens, f_o, logits, centres[idx], positions[idx], options.epsilon_m)
            loss = loss + options.pe_weight * l_pe
            totals["loss_pe"] += l_pe.item()
            totals["valid_share"] += valid.item()
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        bar.set_postfix(loss=f"{loss.item():.3f}")
    return {k: v / max(1, n_batches) for k, v in totals.items()}


def train(options: TrainOptions, on_epoch: Callable[[dict[str, Any]], None], dataset: object = None) -> Path:
    """Run (or resume) both stages; returns out_dir/last.pt (epoch_NN.pt, pr_end.pt keep each epoch, stage 1).

    `dataset` defaults to load_dataset(options.data_dir); tests pass an in-memory one with the same API.
    """
    torch.set_num_threads(options.threads)
    torch.manual_seed(options.seed)
    options.out_dir.mkdir(parents=True, exist_ok=True)
    ckpt_path = options.out_dir / "last.pt"
    dataset = dataset if dataset is not None else load_dataset(options.data_dir)
    state: dict[str, Any] = {"epoch_done": 0, "history": [], "train_seconds": 0.0}
    if options.resume and ckpt_path.is_file():
        payload = read_checkpoint(ckpt_path)
        cfg = ModelConfig.from_dict(payload["config"])
        tokenizer_json = payload["tokenizer_json"]
        model = build_model(cfg, tokenizer_json)
        model.load_state_dict(payload["model"])
        state = {k: payload[k] for k in ("epoch_done", "history", "train_seconds")}
    elif options.init_from is not None:
        model, tokenizer_json = model_from_checkpoint(options.init_from, options.overrides)
        cfg = model.cfg
    else:
        cfg = get_config(options.config).with_overrides(**options.overrides)
        tokenizer_json = _tokenizer_for(cfg, dataset)
        model = build_model(cfg, tokenizer_json)
        if options.pretrained is not None:
            load_open_clip_weights(model, options.pretrained)
    optimizer = torch.optim.Adam(model.parameters(), lr=options.lr)
    if options.resume and ckpt_path.is_file():
        optimizer.load_state_dict(payload["optimizer"])
    tokenizer = HintTokenizer(tokenizer_json, paragraph=cfg.text_fusion == "paragraph")
    train_q = load_queries(dataset, "train", tokenizer)
    val_q = load_queries(dataset, "val", tokenizer)
    val_pick = np.random.default_rng(options.seed).permutation(len(val_q))[: options.val_queries]
    val_q = QuerySet(
        val_q.token_ids[val_pick], *(a[val_pick] for a in (val_q.tile_ids, val_q.tile_centres_xy, val_q.positions_xy))
    )
    train_tiles = TileInputs(dataset, np.unique(train_q.tile_ids), cfg)
    # Per-epoch validation: the picked queries against a database of their own tiles (cheap; the full split
    # database is what `toloc-edge evaluate` scores).
    val_ids = np.unique(val_q.tile_ids)
    val_tiles = TileInputs(dataset, val_ids, cfg)
    steps_per_epoch = stage_steps_per_epoch(len(train_q), options)
    total_epochs = options.epochs_pr + options.epochs_joint
    for epoch in range(state["epoch_done"], total_epochs):
        started = time.perf_counter()
        joint = epoch >= options.epochs_pr and cfg.pe_head != "none"
        stage_epoch = epoch - options.epochs_pr if epoch >= options.epochs_pr else epoch
        stage_epochs = options.epochs_joint if epoch >= options.epochs_pr else options.epochs_pr
        losses = _run_epoch(
            model,
            optimizer,
            train_tiles,
            train_q,
            options,
            joint,
            epoch,
            stage_epoch * steps_per_epoch,
            stage_epochs * steps_per_epoch,
        )
        database = encode_database(model, val_tiles, dataset.tile_centres_xy[val_ids])
        val = evaluate(model, database, val_q, pe_as_centre=not joint)
        state["train_seconds"] += time.perf_counter() - started
        record = {
            "epoch": epoch + 1,
            "stage": "joint" if joint else "pr",
            **losses,
            "tau": float(1.0 / model.logit_scale.exp().clamp(max=100.0).item()),
            "val_subset_Z": val["Z"],
            "val_subset_queries": val["queries"],
            "val_R@1_eta25m": val["R@1_eta25m"],
            "val_R@5_eta25m": val["R@5_eta25m"],
            "val_SR@10m": val["SR@10m"],
            "seconds": state["train_seconds"],
        }
        state["history"].append(record)
        state["epoch_done"] = epoch + 1
        save_checkpoint(ckpt_path, model, tokenizer_json, {**state, "optimizer": optimizer.state_dict()})
        shutil.copyfile(ckpt_path, options.out_dir / f"epoch_{epoch + 1:02d}.pt")
        if epoch + 1 == options.epochs_pr:
            shutil.copyfile(ckpt_path, options.out_dir / "pr_end.pt")
        on_epoch(record)
    return ckpt_path
