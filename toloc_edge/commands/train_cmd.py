"""`toloc-edge train` and `toloc-edge evaluate`: the build side, imported lazily (needs the [train] extra)."""

from __future__ import annotations

import json
import os
import resource
import time
from pathlib import Path

import click
import typer

from toloc_edge.commands import runtime_cmd
from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.lazy import import_build_module
from toloc_edge.commands.output import PER_QUERY_OPT, emit_report
from toloc_edge.errors import InputFileError, UsageError


def _emit(record: dict) -> None:
    typer.echo(json.dumps(record, sort_keys=True))


def _peak_rss_mib() -> float:
    """Peak resident memory of this process (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# Options that only one mode reads: given to the other, they are refused rather than silently ignored.
QUERIES_ONLY = ("epochs_pr", "epochs_joint", "steps_per_epoch", "pretrained")
GENERATOR_ONLY = (
    "minutes",
    "samples",
    "pr_share",
    "val_data",
    "listing",
    "eval_every",
    "hard_negatives",
    "symmetries",
    "observed_share",
)


def _refuse_other_mode(ctx: typer.Context, from_queries: bool) -> None:
    """UsageError naming the first option given on the command line that the chosen mode does not read."""
    other = GENERATOR_ONLY if from_queries else QUERIES_ONLY
    for name in other:
        if ctx.get_parameter_source(name) == click.core.ParameterSource.COMMANDLINE:
            flag = next("/".join(p.opts + p.secondary_opts) for p in ctx.command.params if p.name == name)
            if from_queries:
                raise UsageError(f"{flag} is for generator training; --from-queries would ignore it")
            raise UsageError(f"{flag} needs --from-queries; generator training would ignore it")


def train(
    ctx: typer.Context,
    data: list[Path] = typer.Option(..., "--data", help="Dataset folder(s) to train on; repeat for more cities."),
    out: Path = typer.Option(..., "--out", help="Run folder: last.pt, best.pt, curve.jsonl, run.json."),
    minutes: float = typer.Option(0.0, "--minutes", help="Wall-clock budget; stops cleanly with best.pt (0: none)."),
    samples: int = typer.Option(150_000, "--samples", help="Training samples in all (fresh from the generator)."),
    pr_share: float = typer.Option(0.4, "--pr-share", help="Share of the budget in stage 1 (PR only)."),
    val_data: Path = typer.Option(None, "--val-data", help="Dataset whose val split scores the run [first with one]."),
    listing: str = typer.Option(None, "--listing", help="all | nearest-N for generated hints [val data's]."),
    eval_every: int = typer.Option(12_800, "--eval-every", help="Samples between val evaluations and checkpoints."),
    hard_negatives: bool = typer.Option(True, "--hard-negatives/--no-hard-negatives", help="Near and look-alike."),
    symmetries: bool = typer.Option(True, "--symmetries/--no-symmetries", help="The 8 symmetries of the square."),
    from_queries: bool = typer.Option(False, "--from-queries", help="Train on the fixed query files (epochs)."),
    config: str = typer.Option("tiny", help="Backbone config: tiny, clip-b32, clip-b16, siglip-b16-224."),
    epochs_pr: int = typer.Option(20, "--epochs-pr", help="--from-queries: stage 1 epochs (PR only)."),
    epochs_joint: int = typer.Option(20, "--epochs-joint", help="--from-queries: stage 2 epochs (PR + PE)."),
    steps_per_epoch: int = typer.Option(0, "--steps-per-epoch", help="--from-queries: step cap an epoch (0: all)."),
    pretrained: Path = typer.Option(None, "--pretrained", help="--from-queries: local open_clip checkpoint."),
    pe_head: str = typer.Option(None, "--pe-head", help="toa | mlp | none [config's: toa]."),
    pe_readout: str = typer.Option(None, "--pe-readout", help="TOA readout: heatmap | flatten [heatmap]."),
    pooling: str = typer.Option(None, "--pooling", help="direction | global [direction]."),
    text_fusion: str = typer.Option(None, "--text-fusion", help="hints | paragraph [hints]."),
    text_layers: int = typer.Option(None, "--text-layers", help="Text tower layers [config's: 2]."),
    batch_size: int = typer.Option(64, "--batch-size", help="Queries per batch (a multiple of 4)."),
    lr: float = typer.Option(5e-4, "--lr", help="Peak Adam learning rate (1e-5 for pretrained backbones)."),
    warmup_steps: int = typer.Option(100, "--warmup-steps", help="Linear warmup steps at the start of each stage."),
    epsilon_m: float = typer.Option(25.0, "--epsilon-m", help="Validity threshold on the top-1 tile (L1, m)."),
    val_queries: int = typer.Option(1000, "--val-queries", help="Fixed val subset scored at every evaluation."),
    init_from: Path = typer.Option(None, "--init-from", help="Start from a checkpoint's weights and config."),
    seed: int = typer.Option(0, "--seed", help="Seed of initialization and sampling."),
    threads: int = typer.Option(2, "--threads", help="torch intra-op threads."),
    resume: bool = typer.Option(False, "--resume", help="Continue from OUT/last.pt."),
    observed_share: float = typer.Option(
        0.0,
        "--observed-share",
        help="Share of generator samples described by an observer (drop, casual, mix, omit-one or nearest-1..5, "
        "maps/observer.py) instead of the full listing (0: full listing only).",
    ),
) -> None:
    """Train TOLoc in two stages on fresh generator samples; one JSON line per evaluation on stdout."""
    _refuse_other_mode(ctx, from_queries)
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
    if text_layers is not None and text_layers < 1:
        raise UsageError("--text-layers must be at least 1")
    overrides = {name: value for name, (value, _) in choices.items()} | {"text_layers": text_layers}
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
        with Heartbeat("train"):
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
        if not 0.0 <= observed_share <= 1.0:
            raise UsageError("--observed-share must lie in [0, 1]")
        # idle OpenMP threads sleep instead of spinning: on 2 shared cores spinning made each step 5x slower
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
        gen = import_build_module("export.train_generator", "train")
        options = gen.GeneratorOptions(
            data_dirs=list(data), out_dir=out, val_data=val_data, config=config, overrides=overrides,
            samples=samples, minutes=minutes, pr_share=pr_share, batch_size=batch_size, lr=lr,
            warmup_steps=warmup_steps, epsilon_m=epsilon_m, eval_every=eval_every, val_queries=val_queries,
            listing=listing, hard_negatives=hard_negatives, symmetries=symmetries, seed=seed, threads=threads,
            resume=resume, init_from=init_from, observed_share=observed_share,
        )  # fmt: skip
        with Heartbeat("train"):
            checkpoint = gen.train_generator(options, _emit, lambda line: typer.echo(line, err=True))
    seconds = time.perf_counter() - started
    typer.echo(f"trained in {seconds:.1f} s, peak memory {_peak_rss_mib():.0f} MiB -> {checkpoint}", err=True)
    _emit({"checkpoint": str(checkpoint), "wall_seconds": seconds, "peak_rss_mib": _peak_rss_mib()})


def evaluate(
    checkpoint: Path = typer.Argument(
        None, help="Checkpoint of toloc-edge train or a model package folder (or give --bundle)."
    ),
    data: Path = typer.Option(..., "--data", help="Dataset folder."),
    split: str = typer.Option("val", "--split", help="Split to evaluate: all its tiles are the database."),
    pe_as_center: bool = typer.Option(False, "--pe-as-center", help="PR only: predict the top-1 tile centre."),
    with_pr_only: bool = typer.Option(False, "--with-pr-only", help="Add the PR-only row (same database)."),
    max_queries: int = typer.Option(
        0, "--max-queries", help="A subsample of the queries (0: all): seeded (checkpoint), evenly spaced (--bundle)."
    ),
    as_json: bool = typer.Option(False, "--json", help="One JSON object on stdout."),
    out: Path = typer.Option(None, "--out", help="Also write the JSON report to this file."),
    threads: int = typer.Option(1, "--threads", help="torch intra-op threads."),
    bundle: Path = runtime_cmd.EVAL_BUNDLE_OPT,
    method: str = runtime_cmd.EVAL_METHOD_OPT,
    per_query: bool = PER_QUERY_OPT,
    observer: str = runtime_cmd.EVAL_OBSERVER_OPT,
    walks: int = typer.Option(
        0,
        "--walks",
        min=0,
        help="Score N generated walks instead (5 steps of 15-30 m along roads and paths, 5 % odometry noise, "
        "worded by --observer, default casual): SR, places fitting and ECE after 1, 2, 3 and 5 descriptions.",
    ),
) -> None:
    """Recall@{1,5,10} at eta 10/25 m, SR@{5,10,25} m, LE percentiles, Z and query count."""
    if walks:
        walk_mod = import_build_module("export.evaluate_walks", "maps")
        with Heartbeat("evaluate"):
            report = walk_mod.evaluate_walks(bundle, data, split, walks, observer=observer or "casual")
        return emit_report(report, as_json, out, walk_mod.format_walks, per_query)
    if bundle is not None or checkpoint is None:
        return runtime_cmd.evaluate_bundle(
            bundle, data, split, threads, as_json, out, method, per_query, max_queries, observer
        )
    if observer is not None:
        raise UsageError("--observer needs --bundle (the runtime's search answers observed descriptions)")
    eval_mod = import_build_module("export.evaluate_split", "train")
    with Heartbeat("evaluate"):
        report = eval_mod.evaluate_checkpoint(checkpoint, data, split, pe_as_center, threads, max_queries, with_pr_only)
    emit_report(report, as_json, out, lambda r: json.dumps(r, indent=2, sort_keys=True), per_query)
