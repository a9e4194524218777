"""Runtime verbs: `localize` (text -> position), `bench` (latency, scaling), `evaluate --bundle` (metrics)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import click
import typer

from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.output import emit_report, json_line
from toloc_edge.errors import UsageError, UserError
from toloc_edge.sessions import DEFAULT_THREADS
from toloc_edge.shipped import resolve_bundle

BUNDLE_OPT = typer.Option(None, "--bundle", help="Bundle (.tolb); default: the one shipped in the package.")
THREADS_OPT = typer.Option(DEFAULT_THREADS, "--threads", min=1, help="onnxruntime intra-op threads.")
# toloc_edge.runtime.METHODS, written out so that `localize -h` does not import the runtime (a test keeps them equal)
METHOD_CHOICES = ("search", "toa")


def _queries(text: str) -> Iterator[str]:
    """The query texts: the argument itself, or one per line of stdin when it is '-'."""
    if text != "-":
        yield text
        return
    for line in sys.stdin:
        yield line.rstrip("\r\n")


_PICKED = {
    "learned prior": "the learned prior picked this one",
    "posterior mass": "this one holds the most of the likely positions within 10 m",
    "shard size": "its shard holds the most of the positions that fit",
}


def _count(n: int, noun: str) -> str:
    """'1 place', '3 places'."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _ambiguity_line(found: dict[str, Any]) -> str:
    """One line on how many places fit the description as well as the answer, whether the answer sees everything
    the text names (or only the most of it that any place does), and how sure the answer is."""
    confidence = found.get("confidence_10m")
    sure = "" if confidence is None else f"; P(within 10 m) = {confidence:.2f}"
    places, count = found["places_fitting_equally"], _count(found["places_fitting_equally"], "place")
    positions = _count(found["positions_fitting_equally"], "grid position")
    if found.get("explains_all", True):
        fit = (
            "the answer shows everything this description names"
            if places == 1
            else f"{count} fit equally well, each showing everything this description names"
        )
    else:
        fit = f"no place shows everything this description names; the most likely: {count}"
    if places == 1:
        return f"{fit} ({positions}){sure}"
    return f"{fit}, spread over {found['spread_m']:.0f} m; {_PICKED[found['picked_by']]}{sure}"


def _tile_phrase(record: dict[str, Any], tile_size_m: float | None) -> str:
    """Where the answer lies: in its tile, or outside it (an offset beyond half a tile), never the one as the
    other."""
    dx, dy = record["offset_m"]
    tile = record["answer_tile"]
    if tile_size_m is None or max(abs(dx), abs(dy)) <= tile_size_m / 2:
        return f"in tile {tile}"
    if record["answered_by"] == "search":
        return f"outside every tile, nearest tile {tile}"
    return f"outside its tile {tile}"


def _answered_line(record: dict[str, Any], tile_size_m: float | None) -> str:
    """The first line of a text answer: what answered, the place (for the search) and the tile it lies in."""
    dx, dy = record["offset_m"]
    east, north = ("east" if dx >= 0 else "west"), ("north" if dy >= 0 else "south")
    offset = f"{abs(dx):.3f} m {east}, {abs(dy):.3f} m {north} of its centre"
    where = _tile_phrase(record, tile_size_m)
    found = record.get("search")
    if record["answered_by"] == "search" and found:
        near = _count(found["places"][0]["positions"], "likely grid position")
        return f"answered by search ({near} within 10 m) {where}, {offset}"
    return f"answered by {record['answered_by']} {where}: {offset}"


def _format_text(record: dict[str, Any], tile_size_m: float | None = None) -> str:
    """The human-readable answer, what was understood and what answered first; `tile_size_m` tells an offset
    inside its tile from one outside it."""
    lines = [
        record["read_as"],
        _answered_line(record, tile_size_m),
        *([_shard_line(record)] if "shard" in record else []),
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


def _shard_line(record: dict[str, Any]) -> str:
    """Which shard of a region index answered, and how many others fit as well."""
    fitting = record["shards_fitting_equally"]
    if len(fitting) <= 1:
        return f"shard: {record['shard']}"
    return f"shard: {record['shard']} (1 of {len(fitting)} shards fitting equally; its share {fitting[0]['share']:.2f})"


def _near(near: str | None) -> tuple[float, float] | None:
    """--near LAT,LON as two floats; UsageError otherwise."""
    if near is None:
        return None
    try:
        lat_deg, lon_deg = (float(v) for v in near.split(","))
    except ValueError:
        raise UsageError(f"--near takes LAT,LON in degrees (e.g. 60.17,24.94), not {near!r}") from None
    return lat_deg, lon_deg


def _open_localizer(
    bundle: Path | None,
    threads: int,
    near: str | None,
    radius_km: float | None,
    skip_bad_shards: bool,
    exhaustive: bool = False,
) -> tuple[Any, float]:
    """The Localizer of a bundle, or of a region index with its shard options, and its tile size."""
    from toloc_edge.bundle.reader import open_bundle
    from toloc_edge.bundle.region import is_index
    from toloc_edge.region_localizer import RegionLocalizer
    from toloc_edge.runtime import Localizer

    path = resolve_bundle(bundle)
    if not is_index(path):
        if near is not None or radius_km is not None or skip_bad_shards or exhaustive:
            raise UsageError(
                "--near, --radius-km, --skip-bad-shards and --exhaustive need --bundle INDEX (a region index)"
            )
        localizer = Localizer(open_bundle(path), threads=threads)
        return localizer, float(localizer.bundle.manifest["tile_size_m"])
    region = RegionLocalizer.open(path, threads, _near(near), radius_km, skip_bad_shards, exhaustive)
    return region, region.tile_size_m


def _note_skipped(localizer: Any, told: set[str]) -> None:
    """Each shard a region skipped, once, on stderr."""
    for shard, line in getattr(localizer, "skipped", {}).items():
        if shard not in told:
            told.add(shard)
            typer.echo(f"note: skipped, answering from the other shards: {line}", err=True)


def _warn(record: dict[str, Any]) -> None:
    """What the hint reader noticed, on stderr."""
    notes = {
        "missing_hints": "not said (no evidence either way)",
        "merged_hints": "repeated hints merged",
        "unknown_words": "unknown words ignored",
        "unplaced_words": "named where no direction can be read (say it by the compass, or your facing), left out",
        "dropped_classes": "classes beyond the per-hint cap dropped",
    }
    for key, words in notes.items():
        if record[key]:
            typer.echo(f"note: {words}: {', '.join(record[key])}", err=True)


def localize(
    text: str | None = typer.Argument(
        None, help="Query text (hint sentences), or '-' to read one query per stdin line (none with --walk)."
    ),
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
        click_type=click.Choice(METHOD_CHOICES),
        help="search: the best-agreeing place of the whole map, learned similarity as prior (needs the bundle's "
        "description grid, else toa); toa: the paper's retrieval + TOA.",
    ),
    walk: Path | None = typer.Option(
        None,
        "--walk",
        help='A walk: JSON lines {"text": ..., "moved_m": [east, north]} (or "moved": "30 m east"), fused into one '
        "answer a step; one JSON line per step ('-': stdin).",
    ),
    as_geojson: bool = typer.Option(
        False, "--geojson", help="Print the answer (or, with --walk, the whole walk) as GeoJSON in WGS84."
    ),
    near: str | None = typer.Option(
        None, "--near", help="LAT,LON: with --radius-km, answer only from the region index's shards that close."
    ),
    radius_km: float | None = typer.Option(None, "--radius-km", help="The radius of --near, km."),
    skip_bad_shards: bool = typer.Option(
        False, "--skip-bad-shards", help="Region index: answer from the other shards when one is missing or corrupt."
    ),
    exhaustive: bool = typer.Option(
        False,
        "--exhaustive",
        help="Region index: search every shard, also those whose bound shows they cannot fit as well as the answer "
        "(the same answer, slower: the check of the bound).",
    ),
) -> None:
    """Localize hint text on the bundle's map: latitude/longitude, local x/y, top-1 tile, top-K tiles."""
    from toloc_edge.runtime import answer_record

    if (walk is None) == (text is None):
        raise UsageError("give a query TEXT or --walk FILE (not both)")
    localizer, tile_size_m = _open_localizer(bundle, threads, near, radius_km, skip_bad_shards, exhaustive)
    if walk is not None:
        return _walk(localizer, walk, as_geojson)
    assert text is not None
    told: set[str] = set()
    if text == "-":
        localizer.warm_up()
    failed = line_no = 0
    for line_no, query in enumerate(_queries(text), start=1):
        try:
            answer = _run(localizer, query, top_k, method)
            record = answer_record(answer, profile)
        except UsageError as exc:
            _note_skipped(localizer, told)
            if text != "-":
                raise
            failed += 1
            typer.echo(f"error: line {line_no}: {exc}", err=True)
            if as_json:
                typer.echo(json_line({"error": str(exc), "line": line_no}))
            continue
        _note_skipped(localizer, told)
        if as_geojson:
            typer.echo(json_line(answer.to_geojson()))
        elif as_json:
            typer.echo(json_line(record))
        else:
            _warn(record)
            typer.echo(_format_text(record, tile_size_m) + ("\n" if text == "-" else ""))
    if failed:
        raise UsageError(f"{failed} of {line_no} queries refused")


def _walk(localizer: Any, path: Path, as_geojson: bool) -> None:
    """`localize --walk`: one JSON line per step as it is answered (or, with --geojson, the walk at the end); a
    bad line ends the walk with its number (exit 2), the steps before it already printed."""
    from toloc_edge.geojson import walk_geojson
    from toloc_edge.walk_path import read_steps

    try:
        # bytes, each line decoded by read_steps: a line that is not UTF-8 is refused with its number
        lines = sys.stdin.buffer if str(path) == "-" else open(path, "rb")  # noqa: SIM115 (closed below)
    except OSError as exc:
        raise UsageError(f"cannot read the walk {path}: {exc.strerror}") from None
    tracker, answered = localizer.walk(), []
    try:
        for number, step in read_steps(lines):
            try:
                result = tracker.step(step)
            except UsageError as exc:
                raise UsageError(f"line {number}: {exc}") from None
            answered.append(result)
            if not as_geojson:
                typer.echo(json_line(result.to_dict()))
    finally:
        if lines is not sys.stdin.buffer:
            lines.close()
        if as_geojson:
            typer.echo(json_line(walk_geojson(answered)))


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
EVAL_METHODS = ("search", "toa", "hints")
EVAL_OBSERVER_OPT = typer.Option(
    None,
    "--observer",
    help="Score the split's positions as this observer says them (full, nearest-K, drop, casual, mix; "
    "maps.observer) instead of the dataset's own sentences.",
)
EVAL_METHOD_OPT = typer.Option(
    "search",
    "--method",
    click_type=click.Choice(EVAL_METHODS),
    help="With --bundle: search (what localize does by default), toa (the paper's path) or hints (the search "
    "without the learned prior: the limit of the bundle's search space).",
)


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
    observer: str | None = None,
    oracle: bool = False,
) -> None:
    """`evaluate --bundle`: the paper's metrics through the runtime on exactly what ships. `observer`: the split's
    queries as that preset says them; `oracle`: the search scores with that observer's own parameters."""
    from toloc_edge.commands.lazy import import_build_module

    if bundle is None:
        raise UsageError("evaluate needs a CHECKPOINT (torch) or --bundle PATH (runtime)")
    if method not in EVAL_METHODS:
        raise UsageError(f"--method must be one of {', '.join(EVAL_METHODS)}")
    evaluation = import_build_module("export.evaluate_bundle", "maps")
    if observer is not None:
        try:
            import_build_module("maps.observer", "maps").preset(observer)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    with Heartbeat("evaluate"):
        report = evaluation.evaluate_bundle(
            bundle,
            data,
            split,
            batch=EVAL_BATCH,
            threads=threads,
            method=method,
            max_queries=max_queries,
            observer=observer,
            oracle=oracle,
        )
    emit_report(report, as_json, out, evaluation.format_metrics, per_query)
