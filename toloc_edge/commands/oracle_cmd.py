"""`toloc-edge oracle`: the information limit of the hints on a dataset split (needs the [maps] extra)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import typer

from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.lazy import import_build_module
from toloc_edge.commands.output import PER_QUERY_OPT, emit_report


def oracle(
    data_dir: Path = typer.Argument(..., help="Dataset folder written by `maps build`."),
    split: str = typer.Option("val", help="Split whose queries and region are matched."),
    grid_m: float = typer.Option(2.0, "--grid-m", help="Spacing of candidate positions, metres."),
    limit: int = typer.Option(0, help="Only N queries, evenly spaced over the split (0: all)."),
    as_json: bool = typer.Option(False, "--json", help="Print the full JSON report."),
    out: Path = typer.Option(None, "--out", help="Also write the JSON report here."),
    bundle: Path = typer.Option(
        None, "--bundle", help="Candidates are this bundle's description grid (the whole map, as localize sees it)."
    ),
    per_query: bool = PER_QUERY_OPT,
    observer: str = typer.Option(
        None,
        "--observer",
        help="The split's positions as this observer says them (full, nearest-K, drop, casual, mix), scored with "
        "that observer's own parameters: the best any search can do on those descriptions.",
    ),
    walks: int = typer.Option(
        0,
        "--walks",
        min=0,
        help="With --bundle: N generated walks (as `evaluate --walks`: worded by --observer, default casual), each "
        "step scored with that observer's own parameters (a reference: for walks it is no upper bound).",
    ),
) -> None:
    """The information limit: every query scored by the likelihood of the observer who wrote it, over a grid on
    the split's region (or, with --bundle, the bundle's whole description grid); print the metrics."""
    from toloc_edge.errors import UsageError

    if walks and bundle is None:
        raise UsageError("--walks needs --bundle (walks are fused over a bundle's description grid)")
    if walks:
        walk_mod = import_build_module("export.evaluate_walks", "maps")
        with Heartbeat("oracle"):
            report = walk_mod.evaluate_walks(bundle, data_dir, split, walks, observer=observer or "casual", oracle=True)
        return emit_report(report, as_json, out, walk_mod.format_walks, per_query)
    if bundle is not None:
        from toloc_edge.commands.runtime_cmd import evaluate_bundle

        return evaluate_bundle(
            bundle, data_dir, split, 1, as_json, out, "hints", per_query, limit, observer, oracle=True
        )
    if grid_m <= 0:
        raise UsageError("--grid-m must be positive")
    if observer is not None:
        try:
            import_build_module("maps.observer", "maps").preset(observer)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    dataset_mod = import_build_module("maps.dataset", "maps")
    oracle_mod = import_build_module("maps.oracle", "maps")
    ds = dataset_mod.load_dataset(data_dir)
    with Heartbeat("oracle"), typer.progressbar(length=1, label="candidates", file=sys.stderr) as bar:
        seen = [0]

        def progress(done: int, total: int) -> None:
            bar.length = total
            bar.update(done - seen[0])
            seen[0] = done

        report = oracle_mod.run_oracle(ds, split, grid_m, limit or None, progress, observer)
    emit_report(report, as_json, out, lambda r: json.dumps(r, indent=2, sort_keys=True), per_query)
