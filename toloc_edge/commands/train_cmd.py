"""`toloc-edge train` and `toloc-edge evaluate`: the build side, imported lazily (needs the [train] extra)."""

from __future__ import annotations

import json
import os
import resource
import time
from pathlib import Path

import click

from toloc_edge.commands import runtime_cmd
from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.lazy import import_build_module
from toloc_edge.commands.output import PER_QUERY_OPT, emit_report
from toloc_edge.commands.params import PATH
from toloc_edge.errors import InputFileError, UsageError


def _emit(record: dict) -> None:
    click.echo(json.dumps(record, sort_keys=True))


def _peak_rss_mib() -> float:
    """Peak resident memory of this process (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@click.command("train")
@click.option(
    "--data", type=PATH, multiple=True, required=True, help="Dataset folder(s) to train on; repeat for more cities."
)
@click.option("--out", type=PATH, required=True, help="Run folder: last.pt, best.pt, curve.jsonl, run.json.")
@click.option("--minutes", type=float, default=0.0, help="Wall-clock budget; stops cleanly with best.pt (0: none).")
@click.option("--samples", type=int, default=150_000, help="Training samples in all (fresh from the generator).")
@click.option("--pr-share", type=float, default=0.4, help="Share of the budget in stage 1 (PR only).")
@click.option("--val-data", default=None, type=PATH, help="Dataset whose val split scores the run [first with one].")
@click.option("--listing", default=None, help="all | nearest-N for generated hints [val data's].")
@click.option("--eval-every", type=int, default=12_800, help="Samples between val evaluations and checkpoints.")
@click.option("--hard-negatives/--no-hard-negatives", default=True, help="Near and look-alike.")
@click.option("--symmetries/--no-symmetries", default=True, help="The 8 symmetries of the square.")
@click.option("--from-queries", default=False, is_flag=True, help="Train on the fixed query files (epochs).")
@click.option("--config", default="tiny", help="Backbone config: tiny, clip-b32, clip-b16, siglip-b16-224.")
@click.option("--epochs-pr", type=int, default=20, help="--from-queries: stage 1 epochs (PR only).")
@click.option("--epochs-joint", type=int, default=20, help="--from-queries: stage 2 epochs (PR + PE).")
@click.option("--steps-per-epoch", type=int, default=0, help="--from-queries: step cap an epoch (0: all).")
@click.option("--pretrained", default=None, type=PATH, help="--from-queries: local open_clip checkpoint.")
@click.option("--pe-head", default=None, help="toa | mlp | none [config's: toa].")
@click.option("--pe-readout", default=None, help="TOA readout: heatmap | flatten [heatmap].")
@click.option("--pooling", default=None, help="direction | global [direction].")
@click.option("--text-fusion", default=None, help="hints | paragraph [hints].")
@click.option("--batch-size", type=int, default=64, help="Queries per batch (a multiple of 4).")
@click.option("--lr", type=float, default=5e-4, help="Peak Adam learning rate (1e-5 for pretrained backbones).")
@click.option("--warmup-steps", type=int, default=100, help="Linear warmup steps at the start of each stage.")
@click.option("--epsilon-m", type=float, default=25.0, help="Validity threshold on the top-1 tile (L1, m).")
@click.option("--val-queries", type=int, default=1000, help="Fixed val subset scored at every evaluation.")
@click.option("--init-from", default=None, type=PATH, help="Start from a checkpoint's weights and config.")
@click.option("--seed", type=int, default=0, help="Seed of initialization and sampling.")
@click.option("--threads", type=int, default=2, help="torch intra-op threads.")
@click.option("--resume", default=False, is_flag=True, help="Continue from OUT/last.pt.")
def train(
    data: tuple[Path, ...],
    out: Path,
    minutes: float,
    samples: int,
    pr_share: float,
    val_data: Path | None,
    listing: str | None,
    eval_every: int,
    hard_negatives: bool,
    symmetries: bool,
    from_queries: bool,
    config: str,
    epochs_pr: int,
    epochs_joint: int,
    steps_per_epoch: int,
    pretrained: Path | None,
    pe_head: str | None,
    pe_readout: str | None,
    pooling: str | None,
    text_fusion: str | None,
    batch_size: int,
    lr: float,
    warmup_steps: int,
    epsilon_m: float,
    val_queries: int,
    init_from: Path | None,
    seed: int,
    threads: int,
    resume: bool,
) -> None:
    """Train TOLoc in two stages on fresh generator samples; one JSON line per evaluation on stdout."""
    for folder in data:
        if not (folder / "meta.json").is_file():
            raise InputFileError(
                f"{folder} is not a dataset folder (no meta.json): build one with `toloc-edge maps build`"
            )
    choices = {
        "pe_head": (pe_head, ("toa", "mlp", "none")),
        "pe_readout": (pe_readout, ("heatmap", "flatten")),
        "pooling": (pooling, ("direction", "global")),
        "text_fusion": (text_fusion, ("hints", "paragraph")),
    }
    for name, (value, allowed) in choices.items():
        if value is not None and value not in allowed:
            raise UsageError(f"--{name.replace('_', '-')} must be one of {', '.join(allowed)}")
    configs = import_build_module("export.configs", "train")
    if config not in configs.REGISTRY:
        raise UsageError(f"unknown --config {config!r}; known: {', '.join(configs.REGISTRY)}")
    overrides = {name: value for name, (value, _) in choices.items()}
    started = time.perf_counter()
    if from_queries:
        if len(data) != 1:
            raise UsageError("--from-queries trains on one dataset folder")
        train_mod = import_build_module("export.train", "train")
        options = train_mod.TrainOptions(
            data_dir=data[0], out_dir=out, config=config, epochs_pr=epochs_pr, epochs_joint=epochs_joint,
            overrides=overrides, batch_size=batch_size, lr=lr, warmup_steps=warmup_steps, epsilon_m=epsilon_m,
            steps_per_epoch=steps_per_epoch, val_queries=val_queries, pretrained=pretrained, init_from=init_from,
            seed=seed, threads=threads, resume=resume,
        )  # fmt: skip
        checkpoint = train_mod.train(options, _emit)
    else:
        if configs.REGISTRY[config].map_input != "histogram" or configs.REGISTRY[config].tokenizer != "wordlevel":
            raise UsageError(
                f"--config {config} trains only with --from-queries (the generator feeds tiny-style towers)"
            )
        if batch_size % 4 or batch_size <= 0:
            raise UsageError("--batch-size must be a positive multiple of 4 (groups of anchor and negatives)")
        if not 0.0 <= pr_share <= 1.0:
            raise UsageError("--pr-share must lie in [0, 1]")
        # idle OpenMP threads sleep instead of spinning: on 2 shared cores spinning made each step 5x slower
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        gen = import_build_module("export.train_generator", "train")
        options = gen.GeneratorOptions(
            data_dirs=list(data), out_dir=out, val_data=val_data, config=config, overrides=overrides,
            samples=samples, minutes=minutes, pr_share=pr_share, batch_size=batch_size, lr=lr,
            warmup_steps=warmup_steps, epsilon_m=epsilon_m, eval_every=eval_every, val_queries=val_queries,
            listing=listing, hard_negatives=hard_negatives, symmetries=symmetries, seed=seed, threads=threads,
            resume=resume, init_from=init_from,
        )  # fmt: skip
        checkpoint = gen.train_generator(options, _emit, lambda line: click.echo(line, err=True))
    seconds = time.perf_counter() - started
    click.echo(f"trained in {seconds:.1f} s, peak memory {_peak_rss_mib():.0f} MiB -> {checkpoint}", err=True)
    _emit({"checkpoint": str(checkpoint), "wall_seconds": seconds, "peak_rss_mib": _peak_rss_mib()})


@click.command("evaluate")
@click.argument(
    "checkpoint", type=PATH, required=False, help="Checkpoint written by toloc-edge train (or give --bundle)."
)
@click.option("--data", type=PATH, required=True, help="Dataset folder.")
@click.option("--split", default="val", help="Split to evaluate: all its tiles are the database.")
@click.option("--pe-as-center", default=False, is_flag=True, help="PR only: predict the top-1 tile centre.")
@click.option("--with-pr-only", default=False, is_flag=True, help="Add the PR-only row (same database).")
@click.option(
    "--max-queries",
    type=int,
    default=0,
    help="A subsample of the queries (0: all): seeded (checkpoint), evenly spaced (--bundle).",
)
@click.option("--json", "as_json", default=False, is_flag=True, help="One JSON object on stdout.")
@click.option("--out", default=None, type=PATH, help="Also write the JSON report to this file.")
@click.option("--threads", type=int, default=1, help="torch intra-op threads.")
@runtime_cmd.EVAL_BUNDLE_OPT
@runtime_cmd.EVAL_METHOD_OPT
@PER_QUERY_OPT
def evaluate(
    checkpoint: Path | None,
    data: Path,
    split: str,
    pe_as_center: bool,
    with_pr_only: bool,
    max_queries: int,
    as_json: bool,
    out: Path | None,
    threads: int,
    bundle: Path | None,
    method: str,
    per_query: bool,
) -> None:
    """Recall@{1,5,10} at eta 10/25 m, SR@{5,10,25} m, LE percentiles, Z and query count."""
    if bundle is not None or checkpoint is None:
        return runtime_cmd.evaluate_bundle(bundle, data, split, threads, as_json, out, method, per_query, max_queries)
    eval_mod = import_build_module("export.evaluate_split", "train")
    with Heartbeat("evaluate"):
        report = eval_mod.evaluate_checkpoint(checkpoint, data, split, pe_as_center, threads, max_queries, with_pr_only)
    emit_report(report, as_json, out, lambda r: json.dumps(r, indent=2, sort_keys=True), per_query)
