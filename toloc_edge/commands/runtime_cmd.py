"""Runtime verbs: `localize` (text -> position), `bench` (latency, scaling), `evaluate --bundle` (metrics)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import typer

from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.output import emit_report, json_line
from toloc_edge.errors import UsageError, UserError
from toloc_edge.sessions import DEFAULT_THREADS
from toloc_edge.shipped import resolve_bundle

BUNDLE_OPT = typer.Option(None, "--bundle", help="Bundle (.tolb); default: the one shipped in the package.")
THREADS_OPT = typer.Option(DEFAULT_THREADS, "--threads", min=1, help="onnxruntime intra-op threads.")


def _queries(text: str) -> Iterator[str]:
    """The query texts: the argument itself, or one per line of stdin when it is '-'."""
    if text != "-":
        yield text
        return
    for line in sys.stdin:
        yield line.rstrip("\r\n")


_PICKED = {"learned prior": "the learned prior picked this one", "size": "this one covers the most positions"}


def _ambiguity_line(found: dict[str, Any]) -> str:
    """One line on how many places fit the description as well as the answer, and how sure it is."""
    confidence = found.get("confidence_10m")
    sure = "" if confidence is None else f"; P(within 10 m) = {confidence:.2f}"
    if found["places_fitting_equally"] == 1:
        return f"1 place fits this description best ({found['positions_fitting_equally']} grid positions){sure}"
    return (
        f"{found['places_fitting_equally']} places fit this description equally well, spread over "
        f"{found['spread_m']:.0f} m; {_PICKED[found['picked_by']]}{sure}"
    )


def _answered_line(record: dict[str, Any]) -> str:
    """The first line of a text answer: what answered, the place (for the search) and the tile it lies in."""
    offset = f"{record['offset_m'][0]:.3f} m east, {record['offset_m'][1]:.3f} m north of its centre"
    found = record.get("search")
    if record["answered_by"] == "search" and found:
        return (
            f"answered by search: place 1 of {found['places_fitting_equally']} "
            f"({found['places'][0]['positions']} grid positions) in tile {record['answer_tile']}, {offset}"
        )
    return f"answered by {record['answered_by']} in tile {record['answer_tile']}: {offset}"


def _format_text(record: dict[str, Any]) -> str:
    """The human-readable answer, what answered first."""
    lines = [
        _answered_line(record),
        f"lat, lon: {record['lat_deg']:.7f}, {record['lon_deg']:.7f}",
        f"x, y: {record['x_m']:.3f} m, {record['y_m']:.3f} m (local frame, east/north)",
    ]
    if "search" in record:
        lines.append(_ambiguity_line(record["search"]))
    if record["candidates"]:
        lines += [
            f"learned top-1 tile: {record['tile']} (score {record['score']:.6f})",
            f"learned top-{len(record['candidates'])} tiles:",
        ]
    for rank, cand in enumerate(record["candidates"], start=1):
        x_m, y_m = cand["centre_xy_m"]
        lines.append(f"  {rank:2d}. tile {cand['tile']:6d}  score {cand['score']:.6f}  centre ({x_m:.3f}, {y_m:.3f})")
    if "timings_ms" in record:
        stages = ", ".join(f"{k} {v:.3f}" for k, v in record["timings_ms"].items())
        lines.append(f"time (ms): {stages}")
    return "\n".join(lines)


def _warn(record: dict[str, Any]) -> None:
    """What the hint reader noticed, on stderr."""
    notes = {
        "missing_hints": "hints missing, read as None",
        "merged_hints": "repeated hints merged",
        "unknown_words": "unknown words ignored",
        "dropped_classes": "classes beyond the per-hint cap dropped",
    }
    for key, words in notes.items():
        if record[key]:
            typer.echo(f"note: {words}: {', '.join(record[key])}", err=True)


def localize(
    text: str = typer.Argument(..., help="Query text (hint sentences), or '-' to read one query per stdin line."),
    bundle: Path | None = BUNDLE_OPT,
    top_k: int = typer.Option(
        0,
        "--top-k",
        min=0,
        help="Learned top-K tiles to report (0: none; the search then runs the model only "
        "when several places fit equally).",
    ),
    as_json: bool = typer.Option(False, "--json", help="One JSON object per query on stdout, nothing else."),
    profile: bool = typer.Option(False, "--profile", help="Add per-stage times (ms)."),
    threads: int = THREADS_OPT,
    method: str = typer.Option(
        "search",
        "--method",
        help="search: the best-agreeing place of the whole map, learned similarity as prior (needs the bundle's "
        "description grid, else toa); toa: the paper's retrieval + TOA.",
    ),
) -> None:
    """Localize hint text on the bundle's map: latitude/longitude, local x/y, top-1 tile, top-K tiles."""
    from toloc_edge.runtime import METHODS, Localizer, answer_record

    if method not in METHODS:
        raise UsageError(f"--method must be one of {', '.join(METHODS)}")
    localizer = Localizer.open(resolve_bundle(bundle), threads=threads)
    if text == "-":
        localizer.warm_up()
    failed = line_no = 0
    for line_no, query in enumerate(_queries(text), start=1):
        try:
            record = answer_record(_run(localizer, query, top_k, method), profile)
        except UsageError as exc:
            if text != "-":
                raise
            failed += 1
            typer.echo(f"error: line {line_no}: {exc}", err=True)
            if as_json:
                typer.echo(json_line({"error": str(exc), "line": line_no}))
            continue
        if as_json:
            typer.echo(json_line(record))
        else:
            _warn(record)
            typer.echo(_format_text(record) + ("\n" if text == "-" else ""))
    if failed:
        raise UsageError(f"{failed} of {line_no} queries refused")


def _run(localizer: Any, query: str, top_k: int, method: str) -> Any:
    """One localization; onnxruntime failures become one-line runtime errors (exit 1)."""
    try:
        return localizer.localize(query, top_k_tiles=top_k, method=method)
    except UserError:
        raise
    except Exception as exc:
        raise UserError(f"localization failed: {type(exc).__name__}: {exc}".splitlines()[0]) from exc


def bench(
    bundle: Path | None = BUNDLE_OPT,
    queries: int = typer.Option(300, "--queries", min=10, help="Warm queries timed per thread setting."),
    threads: list[int] = typer.Option([1, 2], "--threads", help="Thread counts to measure (repeatable)."),
    data: Path | None = typer.Option(None, "--data", help="Dataset folder to draw real queries from."),
    split: str = typer.Option("val", "--split", help="Split of --data."),
    scaling: bool = typer.Option(False, "--scaling", help="Also time retrieval over synthetic 10K-1M tiles."),
    vs_torch: Path | None = typer.Option(
        None, "--vs-torch", help="Checkpoint or model package folder: compare with torch eager."
    ),
    as_json: bool = typer.Option(False, "--json", help="Print the report as JSON."),
    out: Path | None = typer.Option(None, "--out", help="Also save the JSON report here."),
) -> None:
    """Measure load time, first-query and warm per-stage latency, queries/s and memory."""
    from toloc_edge.bench import format_report

    path = resolve_bundle(bundle)
    with Heartbeat("bench"):
        report = _bench(path, queries, threads, data, split, scaling, vs_torch)
    emit_report(report, as_json, out, format_report)


def _bench(
    path: Path, queries: int, threads: list[int], data: Path | None, split: str, scaling: bool, vs_torch: Path | None
) -> dict[str, Any]:
    """The bench report, with the build side's extras when asked for."""
    from toloc_edge.bench import bench_report, synthetic_queries
    from toloc_edge.commands.lazy import import_build_module
    from toloc_edge.runtime import Localizer

    if data is not None:
        hints, _ = import_build_module("export.evaluate_bundle", "maps").read_queries(data, split)
        texts = [" ".join(h) for h in hints] * (queries // len(hints) + 1)
        texts, source = texts[:queries], f"dataset {data} split {split}"
    else:
        texts, source = synthetic_queries(path, queries)
    report = bench_report(path, texts, source, threads)
    if scaling:
        report["scaling"] = import_build_module("export.bench_scaling", "maps").scaling_report(Localizer.open(path))
    if vs_torch is not None:
        comparison = import_build_module("export.bench_torch", "train").torch_comparison
        report["vs_torch"] = comparison(path, vs_torch, texts, threads)
    return report


EVAL_BUNDLE_OPT = typer.Option(None, "--bundle", help="Evaluate this bundle through the runtime instead.")
EVAL_BATCH = 64
EVAL_METHOD_OPT = typer.Option(
    "search",
    "--method",
    help="With --bundle: search (what localize does by default), toa (the paper's path) or hints (the search "
    "without the learned prior: the limit of the bundle's search space).",
)
EVAL_METHODS = ("search", "toa", "hints")


def evaluate_bundle(
    bundle: Path | None,
    data: Path,
    split: str,
    threads: int,
    as_json: bool,
    out: Path | None,
    method: str = "search",
    per_query: bool = False,
    max_queries: int = 0,
) -> None:
    """`evaluate --bundle`: the paper's metrics through the runtime on exactly what ships."""
    from toloc_edge.commands.lazy import import_build_module

    if bundle is None:
        raise UsageError("evaluate needs a CHECKPOINT (torch) or --bundle PATH (runtime)")
    if method not in EVAL_METHODS:
        raise UsageError(f"--method must be one of {', '.join(EVAL_METHODS)}")
    evaluation = import_build_module("export.evaluate_bundle", "maps")
    with Heartbeat("evaluate"):
        report = evaluation.evaluate_bundle(
            bundle, data, split, batch=EVAL_BATCH, threads=threads, method=method, max_queries=max_queries
        )
    emit_report(report, as_json, out, evaluation.format_metrics, per_query)
