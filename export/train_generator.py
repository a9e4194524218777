"""Training on the generator: every batch is fresh positions, offsets and symmetries from the train cities.

Two stages as in the paper (4.3): PR only (symmetric InfoNCE with the sampler's exclusion mask), then PR + PE
(masked L1). Training runs for a number of samples or a wall-clock budget (`minutes`), whichever ends first;
the learning-rate schedule and the stage switch follow the progress through that budget. Every `eval_every`
samples the model is scored on a fixed, seeded subset of the val split (database: the subset's own tiles), one
line is appended to OUT/curve.jsonl, and last.pt (and best.pt, the best joint-stage val SR@10m) is written.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tokenizers import Tokenizer
from torch.nn import functional

from export.checkpoint import build_model, model_from_checkpoint, read_checkpoint, save_checkpoint
from export.configs import ModelConfig, get_config
from export.evaluate import encode_database, evaluate
from export.model import TOLocModel
from export.model_package import init_package_lineage
from export.symmetry import IDENTITY, SYMMETRIES
from export.tokenizer import HintTokenizer, train_wordlevel
from export.train import pe_loss
from export.train_data import QuerySet, TileInputs, load_queries
from export.train_sampler import OBSERVER_FAMILY, Batch, Sampler, city_sources
from maps.dataset import Dataset, load_dataset
from maps.directions import DIRECTIONS
from maps.taxonomy import ALL_CLASSES
from maps.templates import DEFAULT_LISTING, Listing, sentence

# Measured on the 2-core machine this project trains on (tiny, batch 64, 2 threads, quiet: 9 ms a sample; a
# machine shared with other work measured 30-60 ms); for the start-up estimate.
SECONDS_PER_SAMPLE_2_CORES = 0.01
CONTEXT_MARGIN_SHARE = 0.2  # room above the longest measured hint (probes find most, not all, of the longest)
CONTEXT_PROBE_SAMPLES = 4096
VAL_SUBSET_SEED = 0  # one val subset for every run, whatever its --seed, so curves compare


@dataclass
class GeneratorOptions:
    """Everything `toloc-edge train` can set."""

    data_dirs: list[Path]
    out_dir: Path
    val_data: Path | None = None  # default: the first of data_dirs with a val split
    config: str = "tiny"
    overrides: dict[str, Any] = field(default_factory=dict)
    samples: int = 150_000
    minutes: float = 0.0  # 0: no wall-clock budget
    pr_share: float = 0.4  # share of the budget spent in stage 1 (PR only)
    batch_size: int = 64
    lr: float = 5e-4
    warmup_steps: int = 100
    epsilon_m: float = 25.0
    eta_m: float = 25.0
    pe_weight: float = 1.0
    eval_every: int = 12_800
    val_queries: int = 1000
    pool_size: int = 4096
    listing: str | None = None  # default: the val dataset's listing
    hard_negatives: bool = True
    symmetries: bool = True
    seed: int = 0
    threads: int = 2
    resume: bool = False
    init_from: Path | None = None
    observed_share: float = 0.0  # share of samples an observer of export.train_sampler.OBSERVER_FAMILY describes


def pr_loss_excluding(logits: torch.Tensor, exclude: torch.Tensor) -> torch.Tensor:
    """Symmetric InfoNCE where exclude[i, j] marks tile j as no negative for text i (and text i for tile j)."""
    target = torch.arange(len(logits))
    rows = logits.masked_fill(exclude, float("-inf"))
    cols = logits.T.masked_fill(exclude.T, float("-inf"))
    return functional.cross_entropy(rows, target) + functional.cross_entropy(cols, target)


def stage_lr_factor(stage_progress: float, stage_step: int, warmup_steps: int) -> float:
    """Linear warmup over the stage's first steps, cosine decay to 5% of the peak over its progress."""
    decay = 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * min(1.0, max(0.0, stage_progress))))
    return decay * min(1.0, (stage_step + 1) / max(1, warmup_steps))


def vocabulary_tokenizer(context_length: int) -> str:
    """A WordLevel tokenizer over every template word and class name (no corpus needed)."""
    corpus = [sentence(d, list(ALL_CLASSES)) for d in DIRECTIONS] + [sentence(d, []) for d in DIRECTIONS]
    return train_wordlevel(corpus, context_length, extra_words=ALL_CLASSES)


def token_counts(tokenizer_json: str, sentences: list[str]) -> np.ndarray:
    """Tokens per sentence ([EOS] included), without truncation or padding."""
    tokenizer = Tokenizer.from_str(tokenizer_json)
    tokenizer.no_truncation()
    tokenizer.no_padding()
    return np.array([len(e.ids) for e in tokenizer.encode_batch(sentences)], dtype=np.int64)


# the splits a checkpoint may be chosen on, the first a dataset has
SELECTION_SPLITS = ("select", "val")


def _percentiles(counts: np.ndarray) -> dict[str, int]:
    return {"p50": int(np.percentile(counts, 50)), "p99": int(np.percentile(counts, 99)), "max": int(counts.max())}


def _val_dataset(options: GeneratorOptions, datasets: list[Dataset]) -> Dataset:
    if options.val_data is not None:
        return load_dataset(options.val_data)
    for ds in datasets:
        if any(split in ds.splits() for split in SELECTION_SPLITS):
            return ds
    raise ValueError("no dataset with a select or val split: give --val-data")


def selection_split(dataset: Dataset) -> str:
    """The split the best checkpoint is chosen on: `select` where the dataset has it (so that val, the reported
    split, chooses nothing), else `val` (datasets built before the select split)."""
    return next(split for split in SELECTION_SPLITS if split in dataset.splits())


def _fixed_val_subset(dataset: Dataset, tokenizer: HintTokenizer, n: int, seed: int) -> QuerySet:
    queries = load_queries(dataset, selection_split(dataset), tokenizer)
    pick = np.sort(np.random.default_rng(seed).permutation(len(queries))[:n])
    return QuerySet(queries.token_ids[pick], queries.tile_ids[pick], queries.tile_centres_xy[pick],
                    queries.positions_xy[pick])  # fmt: skip


class _Budget:
    """Progress through the run (0..1): samples seen against `samples`, time against `minutes`."""

    def __init__(self, options: GeneratorOptions, seconds_done: float) -> None:
        self.samples = options.samples
        self.seconds = options.minutes * 60.0 if options.minutes > 0 else math.inf
        self.started = time.perf_counter() - seconds_done

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def progress(self, samples_seen: int) -> float:
        return max(samples_seen / self.samples, self.elapsed() / self.seconds)


def _step(
    model: TOLocModel, optimizer: torch.optim.Optimizer, batch: Batch, options: GeneratorOptions, joint: bool
) -> dict[str, float]:
    model.train()
    d_t, hint_tokens = model.text(batch.token_ids, dedup=True)
    f_o = model.map.encode_input(batch.tower_input)
    logits = model.similarity_logits(d_t, model.pooling(f_o))
    loss = pr_loss_excluding(logits, batch.exclusion(options.eta_m))
    out = {"loss_pr": loss.item()}
    if joint:
        l_pe, valid = pe_loss(
            model, d_t, hint_tokens, f_o, logits, batch.tile_centres_xy, batch.positions_xy, options.epsilon_m
        )
        loss = loss + options.pe_weight * l_pe
        out.update(loss_pe=l_pe.item(), valid_share=valid.item())
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    return out


def _setup_model(options: GeneratorOptions, context_length: int) -> tuple[TOLocModel, str, dict[str, Any] | None]:
    ckpt_path = options.out_dir / "last.pt"
    if options.resume and ckpt_path.is_file():
        payload = read_checkpoint(ckpt_path)
        model = build_model(ModelConfig.from_dict(payload["config"]), payload["tokenizer_json"])
        model.load_state_dict(payload["model"])
        return model, payload["tokenizer_json"], payload
    if options.init_from is not None:
        model, tokenizer_json = model_from_checkpoint(options.init_from, options.overrides)
        return model, tokenizer_json, None
    cfg = get_config(options.config).with_overrides(context_length=context_length, **options.overrides)
    tokenizer_json = vocabulary_tokenizer(cfg.context_length)
    return build_model(cfg, tokenizer_json), tokenizer_json, None


def _measure_context_length(sampler_hints: list[str], val_hints: list[str]) -> tuple[int, dict[str, Any]]:
    """Context length from the longest measured hint (+ margin), and the per-source percentiles."""
    probe = vocabulary_tokenizer(256)
    train_counts = token_counts(probe, sampler_hints)
    val_counts = token_counts(probe, val_hints)
    longest = int(max(train_counts.max(), val_counts.max()))
    return longest + max(4, math.ceil(CONTEXT_MARGIN_SHARE * longest)), {
        "train_generated": _percentiles(train_counts),
        "val_split": _percentiles(val_counts),
    }


def train_generator(
    options: GeneratorOptions, on_eval: Callable[[dict[str, Any]], None], on_info: Callable[[str], None]
) -> Path:
    """Run (or resume) the generator training; returns OUT/best.pt (OUT/last.pt when no joint stage ran)."""
    torch.set_num_threads(options.threads)
    torch.manual_seed(options.seed)
    options.out_dir.mkdir(parents=True, exist_ok=True)
    datasets = [load_dataset(d) for d in options.data_dirs]
    val_ds = _val_dataset(options, datasets)
    listing = Listing.parse(options.listing or val_ds.meta.get("listing", DEFAULT_LISTING.name))
    cities = city_sources([(Path(d).name, ds) for d, ds in zip(options.data_dirs, datasets, strict=True)], listing)
    probe_sampler = Sampler(cities, HintTokenizer(vocabulary_tokenizer(256)), 4, options.seed,
                            observed_share=options.observed_share)  # fmt: skip
    probe_sampler.refresh_pool(CONTEXT_PROBE_SAMPLES)
    probe_hints = [s for five in probe_sampler.batch(CONTEXT_PROBE_SAMPLES).hints for s in five]
    val_hints = [s for q in val_ds.queries("val") for s in q.hints]
    context_length, token_stats = _measure_context_length(probe_hints, val_hints)

    model, tokenizer_json, payload = _setup_model(options, context_length)
    cfg = model.cfg
    tokenizer = HintTokenizer(tokenizer_json)
    optimizer = torch.optim.Adam(model.parameters(), lr=options.lr)
    state: dict[str, Any] = {"samples_seen": 0, "steps": 0, "train_seconds": 0.0, "history": [],
                             "best_sr10": -1.0, "stage": "pr", "stage_start_step": 0, "epoch_done": 0}  # fmt: skip
    if payload is not None:
        optimizer.load_state_dict(payload["optimizer"])
        state = {k: payload[k] for k in state}
    run_info = {
        "cities": [c.name for c in cities],
        "element_pixels": {c.name: c.preferred_count for c in cities},
        "listing": listing.name,
        "context_length": cfg.context_length,
        "tokens_per_hint": token_stats,
        "val_data": str(val_ds.root),
        "checkpoint_chosen_on": selection_split(val_ds),
        "options": {k: str(v) if isinstance(v, Path) else v for k, v in vars(options).items() if k != "data_dirs"},
        "data_dirs": [str(d) for d in options.data_dirs],
        "config": cfg.to_dict(),
        "observed_share": options.observed_share,
        "observer_family": [list(kind) for kind in OBSERVER_FAMILY] if options.observed_share > 0 else [],
    }
    if options.init_from is not None and options.init_from.is_dir():  # a package may be replaced by this run's own
        run_info["init_package_lineage"] = init_package_lineage(options.init_from)
    (options.out_dir / "run.json").write_text(json.dumps(run_info, indent=2, sort_keys=True, default=str) + "\n")
    estimate_s = options.samples * SECONDS_PER_SAMPLE_2_CORES
    if options.minutes > 0:
        estimate_s = min(estimate_s, options.minutes * 60.0)
    on_info(f"training {options.samples:,} samples on {', '.join(run_info['cities'])} (listing {listing.name}, "
            f"L={cfg.context_length}); estimated {estimate_s / 60:.0f} min on 2 cores")  # fmt: skip

    sampler = Sampler(cities, tokenizer, cfg.histogram_pool_px, options.seed * 7919 + state["steps"],
                      options.hard_negatives, SYMMETRIES if options.symmetries else (IDENTITY,),
                      options.observed_share)  # fmt: skip
    val_q = _fixed_val_subset(val_ds, tokenizer, options.val_queries, VAL_SUBSET_SEED)
    val_ids = np.unique(val_q.tile_ids)
    val_tiles = TileInputs(val_ds, val_ids, cfg)
    budget = _Budget(options, state["train_seconds"])
    has_joint = cfg.pe_head != "none" and options.pr_share < 1.0
    totals: dict[str, float] = {}
    n_steps_in_window = 0
    next_eval = (state["samples_seen"] // options.eval_every + 1) * options.eval_every
    sampler.refresh_pool(options.pool_size)
    while True:
        progress = budget.progress(state["samples_seen"])
        done = progress >= 1.0
        if has_joint and state["stage"] == "pr" and progress >= options.pr_share and not done:
            _evaluate_and_save(model, optimizer, tokenizer_json, state, options, val_ds, val_tiles, val_ids, val_q,
                               totals, n_steps_in_window, budget, sampler, on_eval)  # fmt: skip
            totals, n_steps_in_window = {}, 0
            shutil.copyfile(options.out_dir / "last.pt", options.out_dir / "pr_end.pt")
            state["stage"], state["stage_start_step"] = "joint", state["steps"]
        if done or state["samples_seen"] >= next_eval:
            _evaluate_and_save(model, optimizer, tokenizer_json, state, options, val_ds, val_tiles, val_ids, val_q,
                               totals, n_steps_in_window, budget, sampler, on_eval)  # fmt: skip
            totals, n_steps_in_window = {}, 0
            next_eval += options.eval_every
            if done:
                break
            sampler.refresh_pool(options.pool_size)
        joint = state["stage"] == "joint"
        stage_progress = (progress - options.pr_share) / (1 - options.pr_share) if joint else progress / (
            options.pr_share if has_joint else 1.0)  # fmt: skip
        factor = stage_lr_factor(stage_progress, state["steps"] - state["stage_start_step"], options.warmup_steps)
        for group in optimizer.param_groups:
            group["lr"] = options.lr * factor
        batch = sampler.batch(options.batch_size)
        for key, value in _step(model, optimizer, batch, options, joint).items():
            totals[key] = totals.get(key, 0.0) + value
        n_steps_in_window += 1
        state["steps"] += 1
        state["samples_seen"] += options.batch_size
        if state["steps"] == 20:
            per_sample = budget.elapsed() / max(1, state["samples_seen"])
            remaining = min(options.samples * per_sample, budget.seconds) - budget.elapsed()
            on_info(f"measured {per_sample * 1000:.1f} ms a sample: about {remaining / 60:.0f} min to go")
    best = options.out_dir / "best.pt"
    return best if best.is_file() else options.out_dir / "last.pt"


def _evaluate_and_save(
    model: TOLocModel,
    optimizer: torch.optim.Optimizer,
    tokenizer_json: str,
    state: dict[str, Any],
    options: GeneratorOptions,
    val_ds: Dataset,
    val_tiles: TileInputs,
    val_ids: np.ndarray,
    val_q: QuerySet,
    totals: dict[str, float],
    n_steps: int,
    budget: _Budget,
    sampler: Sampler,
    on_eval: Callable[[dict[str, Any]], None],
) -> None:
    joint = state["stage"] == "joint"
    database = encode_database(model, val_tiles, val_ds.tile_centres_xy[val_ids])
    val = evaluate(model, database, val_q, pe_as_centre=not joint)
    state["train_seconds"] = budget.elapsed()
    record = {
        "samples_seen": state["samples_seen"],
        "steps": state["steps"],
        "stage": state["stage"],
        **{k: v / max(1, n_steps) for k, v in totals.items()},
        "lr": optimizer.param_groups[0]["lr"],
        "tau": float(1.0 / model.logit_scale.exp().clamp(max=100.0).item()),
        "val_subset_Z": val["Z"],
        "val_subset_queries": val["queries"],
        **{f"val_{k}": val[k] for k in ("R@1_eta25m", "R@5_eta25m", "R@10_eta25m", "SR@5m", "SR@10m", "SR@25m")},
        "hints_at_context_limit": sampler.hints_at_context_limit,
        "seconds": round(state["train_seconds"], 1),
    }
    state["history"].append(record)
    state["epoch_done"] = len(state["history"])
    improved = joint and record["val_SR@10m"] > state["best_sr10"]
    if improved:
        state["best_sr10"] = record["val_SR@10m"]
    save_checkpoint(options.out_dir / "last.pt", model, tokenizer_json, {**state, "optimizer": optimizer.state_dict()})
    if improved:
        shutil.copyfile(options.out_dir / "last.pt", options.out_dir / "best.pt")
    with open(options.out_dir / "curve.jsonl", "a") as fh:
        fh.write(json.dumps(record, sort_keys=True) + "\n")
    on_eval(record)
