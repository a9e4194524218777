"""`evaluate --bundle`: the paper's metrics through the runtime (ONNX graphs + bundle arrays), so what ships
is what is scored. Build side: the dataset folder is read by maps.dataset, its one reader.

Each query's five sentences go through the same hint reader as `localize`. As in the torch evaluation, the
database is the split's tiles: the bundle tiles whose centres are the split's tile centres (all bundle tiles
when none of them is).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from maps.dataset import load_dataset
from toloc_edge import metrics
from toloc_edge.errors import InputFileError
from toloc_edge.observer import ObserverParams, Style
from toloc_edge.runtime import Localizer, confidence_features

EXAMPLES = 4
MAX_K = max(metrics.RECALL_KS)


def read_queries(
    data_dir: Path, split: str, observer: str | None = None, max_queries: int = 0
) -> tuple[list[list[str]], np.ndarray]:
    """(hint sentence lists, true positions float64 [N, 2]) of a dataset split, as written in the dataset or, with
    `observer`, as that observer preset says them at the same positions (maps.observed, seeded). `max_queries`:
    that many, evenly spaced over the split, so a subset spreads over its whole region (0: all)."""
    ds = load_dataset(data_dir)
    records = ds.queries(split)
    if not records:
        raise InputFileError(f"{data_dir} holds no {split!r} queries")
    if observer is not None:
        from maps.observed import observed_hints

        sets, positions = observed_hints(ds, split, observer, limit=max_queries)
        return [list(s) for s in sets], positions
    if max_queries:
        records = records[:: max(1, len(records) // max_queries)][:max_queries]
    return [list(r.hints) for r in records], np.array([r.position_xy for r in records], dtype=np.float64)


def true_observer(data_dir: Path, observer: str | None) -> ObserverParams:
    """The parameters of whoever wrote the queries: the named preset, or the dataset's listing as a preset."""
    from maps.observer import preset
    from maps.oracle import dataset_listing

    if observer is not None:
        return preset(observer)
    listing = dataset_listing(load_dataset(data_dir))
    return preset("full" if listing.cap is None else listing.name)


def split_tile_mask(data_dir: Path, split: str, centres_xy_m: np.ndarray) -> np.ndarray:
    """Bool [Z]: the bundle tiles to retrieve among. A bundle exported from this dataset's tiles (every centre,
    to the millimetre, is one of them) is cut to the split's tiles; any other bundle (a deployment grid over
    the city) keeps all its tiles, as `localize` does."""
    dataset = load_dataset(data_dir)

    def keys(xy: np.ndarray) -> set[tuple[int, int]]:
        return {(round(x * 1000), round(y * 1000)) for x, y in xy}

    bundle_keys = [(round(x * 1000), round(y * 1000)) for x, y in centres_xy_m]
    if not set(bundle_keys) <= keys(dataset.tile_centres_xy):
        return np.ones(len(centres_xy_m), dtype=bool)
    split_keys = keys(dataset.tile_centres_xy[dataset.tile_ids(split)])
    mask = np.array([k in split_keys for k in bundle_keys], dtype=bool)
    return mask if mask.any() else np.ones(len(centres_xy_m), dtype=bool)


def evaluate_bundle(
    bundle_path: Path,
    data_dir: Path,
    split: str,
    batch: int = 64,
    threads: int = 2,
    method: str = "search",
    max_queries: int = 0,
    prior_temperature: float | None = None,
    observer: str | None = None,
    oracle: bool = False,
) -> dict[str, Any]:
    """Recall@K, SR@d and LE percentiles of a bundle on a dataset split, with counts and timing.

    method "search" measures exactly what `localize` does by default, "toa" the paper's path, and "hints" the
    search without the learned prior: the information limit of the bundle's own search space. `observer`: the
    split's queries as that observer preset (maps.observer) says them instead of as the dataset wrote them;
    `oracle`: the search scores them with the true parameters of the observer who wrote them (the limit of the
    bundle's search space for those descriptions; the dataset's own sentences: its listing's preset)."""
    hint_lists, positions = read_queries(data_dir, split, observer, max_queries)
    localizer = Localizer.open(bundle_path, threads=threads)
    if oracle:
        localizer.search_path.styles = [Style(1.0, true_observer(data_dir, observer))]
    if prior_temperature is not None:
        localizer.prior_temperature = prior_temperature
    mask = split_tile_mask(data_dir, split, localizer.centres_xy_m)
    localizer.restrict_database(mask)
    sentences = hint_lists
    rewritten = sum(tuple(h) != localizer.reader.read(" ".join(h)).sentences for h in hint_lists)
    k = min(MAX_K, localizer.d_o.shape[0])
    start = time.perf_counter()
    top_idx, predicted, found = [], [], []
    for lo in range(0, len(sentences), batch):
        idx, _, xy, results = localizer.predict_batch(sentences[lo : lo + batch], k, method)
        top_idx.append(idx)
        predicted.append(xy)
        found.extend(results)
    seconds = time.perf_counter() - start
    idx_all = np.concatenate(top_idx)
    predicted_xy = np.concatenate(predicted)
    report = metrics.localization_report(localizer.centres_xy_m[idx_all], predicted_xy, positions)
    errors_m = metrics.localization_errors_m(predicted_xy, positions)
    return {
        "bundle": str(bundle_path),
        "data": str(data_dir),
        "split": split,
        "queries": len(sentences),
        "Z": int(localizer.d_o.shape[0]),
        "bundle_tiles": int(mask.size),
        "hints_rewritten_by_reader": int(rewritten),
        "metrics": {key: round(value, 4) for key, value in report.items()},
        "seconds": round(seconds, 3),
        "threads": threads,
        "batch": batch,
        "pipeline": "onnxruntime (toloc_edge.runtime)",
        "errors_m": [round(float(e), 2) for e in errors_m],
        **search_summary(localizer, found, errors_m),
        "examples": [
            {"query_index": i, "predicted_xy": [round(float(v), 3) for v in predicted_xy[i]]}
            for i in range(0, len(predicted_xy), max(1, len(predicted_xy) // EXAMPLES))
        ][:EXAMPLES],
        "method": method,
        "observer": observer or "as written in the dataset",
        "scored_with": "the true observer (oracle)" if oracle else "the bundle's observer styles",
    }


def search_summary(localizer: Localizer, found: list[Any], errors_m: np.ndarray) -> dict[str, Any]:
    """Ambiguity of the searched queries, their confidence features and, when the bundle carries a fit, the
    reliability of its 10 m confidence (ten equal-width bins and the expected calibration error)."""
    searched = [i for i, f in enumerate(found) if f is not None]
    if not searched:
        return {}
    places = np.array([found[i].place_count for i in searched])
    features = np.stack([confidence_features(found[i]) for i in searched])
    out: dict[str, Any] = {
        "searched_queries": len(searched),
        "places_fitting_equally": {
            "share_1": round(float((places == 1).mean()), 4),
            "share_2_5": round(float(((places >= 2) & (places <= 5)).mean()), 4),
            "share_over_5": round(float((places > 5).mean()), 4),
            "p50": float(np.median(places)),
        },
        "confidence_features": np.round(features, 5).tolist(),
        "within_10m": [bool(errors_m[i] <= 10.0) for i in searched],
    }
    confidences = [localizer.confidence(found[i]) for i in searched]
    if all(c is not None for c in confidences):
        out["calibration_10m"] = metrics.reliability(np.array(confidences), errors_m[searched] <= 10.0)
    return out


def format_metrics(report: dict[str, Any]) -> str:
    """Human-readable metrics."""
    lines = [f"{report['split']}: {report['queries']} queries over Z = {report['Z']} tiles ({report['seconds']} s)"]
    lines += [f"  {key:>16s}  {value:8.2f}" for key, value in report["metrics"].items()]
    return "\n".join(lines)
