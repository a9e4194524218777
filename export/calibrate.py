"""The 10 m confidence of the place search: a logistic fit of P(answer within 10 m) on the search's own features
(toloc_edge.search_path.confidence_features: the posterior mass near the answer and the ambiguity), fitted on
queries of a selection region under several observers and written into the bundle's manifest, so the device only
evaluates one dot product.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from export.bundle_writer import write_bundle
from export.evaluate_bundle import evaluate_bundle
from export.package_reader import DEFAULT_PACKAGE_DIR
from toloc_edge.bundle import schema
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.errors import InputFileError
from toloc_edge.place_search import PRIOR_OFF_TEMPERATURE
from toloc_edge.shipped import DEFAULT_BUNDLE

L2 = 1e-3
TEMPERATURES = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, PRIOR_OFF_TEMPERATURE)
SWEEP_QUERIES = 2000
# the fit sees every query of the fitting split under each observer (0: all; Helsinki select holds 2,194)
FIT_QUERIES_PER_OBSERVER = 0
# the observers whose descriptions the fit sees: careful and careless, short and long, and the tersest speakers, who
# name one or two things a direction (maps.observer presets)
CALIBRATION_OBSERVERS = ("full", "nearest-3", "drop", "casual", "mix", "omit-one", "nearest-1", "nearest-2")
NEWTON_STEPS = 50


def fit_logistic(features: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Weights of a logistic regression (Newton's method, a small L2 on all but the bias)."""
    x = np.asarray(features, dtype=np.float64)
    y = np.asarray(target, dtype=np.float64)
    w = np.zeros(x.shape[1])
    ridge = np.full(x.shape[1], L2 * len(x))
    ridge[0] = 0.0
    for _ in range(NEWTON_STEPS):
        p = 1.0 / (1.0 + np.exp(-(x @ w)))
        grad = x.T @ (p - y) + ridge * w
        hess = (x * (p * (1 - p))[:, None]).T @ x + np.diag(ridge + 1e-9)
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return w


def calibrate_bundle(
    bundle_path: Path,
    data_dir: Path,
    split: str,
    out: Path,
    threads: int = 1,
    select_split: str | None = None,
    observers: tuple[str, ...] = CALIBRATION_OBSERVERS,
) -> dict[str, Any]:
    """Choose the prior's temperature and fit the confidence through the runtime, then write the bundle again
    with both.

    Both use the split's positions as each of `observers` says them (maps.observer presets; the same number of
    queries each), so that the confidence is honest for careful and careless descriptions alike. The temperature is
    the one of TEMPERATURES with the best mean SR@10 m over `select_split` (default: `split`; ties: the larger,
    which trusts the learned prior less); PRIOR_OFF_TEMPERATURE switches the prior off. The confidence is fitted
    on `split` with the chosen temperature."""
    sweep_split = select_split or split
    per_observer = max(1, SWEEP_QUERIES // len(observers))

    def run(on: str, temperature: float, queries: int) -> list[dict[str, Any]]:
        return [
            evaluate_bundle(
                bundle_path,
                data_dir,
                on,
                threads=threads,
                method="search",
                max_queries=queries,
                prior_temperature=temperature,
                observer=observer,
            )
            for observer in observers
        ]

    sweep = {
        t: float(np.mean([r["metrics"]["SR@10m"] for r in run(sweep_split, t, per_observer)])) for t in TEMPERATURES
    }
    temperature = max(TEMPERATURES, key=lambda t: (sweep[t], t))
    reports = run(split, temperature, FIT_QUERIES_PER_OBSERVER)
    if any("confidence_features" not in r for r in reports):
        raise InputFileError(f"{bundle_path} has no description grid: there is no search to calibrate")
    features = np.concatenate([np.asarray(r["confidence_features"]) for r in reports])
    within = np.concatenate([np.asarray(r["within_10m"], dtype=bool) for r in reports])
    weights = fit_logistic(features, within)
    entry = {
        "features": list(schema.CONFIDENCE_FEATURES),
        "weights": [float(v) for v in weights],
        "target": "within_10m",
        "prior_temperature": temperature,
        "temperature_sweep_sr10": {f"{t:g}": round(v, 2) for t, v in sweep.items()},
        "temperature_chosen_on": {
            "data": Path(data_dir).name,
            "split": sweep_split,
            "queries_per_observer": per_observer,
        },
        "fitted_on": {"data": Path(data_dir).name, "split": split, "queries": len(within)},
        "observers": list(observers),
    }
    write_with_confidence(bundle_path, entry, out)
    return {"confidence": entry, "fit_share_within_10m": round(float(within.mean()), 4)}


def shipped_confidence(package_dir: Path) -> dict[str, Any] | None:
    """The shipped bundle's confidence fit, for a bundle built with the model it belongs to (the default model
    package: the fit reads that model's search); None for another model, or where no shipped bundle is installed."""
    if Path(package_dir).resolve() != DEFAULT_PACKAGE_DIR.resolve() or not DEFAULT_BUNDLE.is_file():
        return None
    return confidence_of(DEFAULT_BUNDLE)


def confidence_of(bundle_path: Path) -> dict[str, Any] | None:
    """A bundle's fitted confidence entry, or None when it carries none."""
    with open_bundle(bundle_path) as bundle:
        entry = bundle.manifest.get("confidence")
    return dict(entry) if isinstance(entry, dict) else None


def copy_confidence(source: Path, bundle_path: Path, out: Path) -> dict[str, Any]:
    """Give a bundle the confidence fitted for another (e.g. an unseen city's bundle the training city's fit), with
    the observer styles of the search it was fitted for: a fit holds only for the likelihood that made its features."""
    entry = confidence_of(source)
    if entry is None:
        raise InputFileError(f"{source} carries no fitted confidence; run 'toloc-edge bundle calibrate' on it first")
    with open_bundle(source) as bundle:
        observer = bundle.manifest.get("observer")
    write_with_confidence(bundle_path, entry, out, observer)
    return {"confidence": entry, "copied_from": str(source), "observer_copied": observer is not None}


def write_with_confidence(
    bundle_path: Path, entry: dict[str, Any], out: Path, observer: dict[str, Any] | None = None
) -> None:
    """Write the bundle again, its manifest carrying the confidence entry (and, where given, these observer
    styles; every payload unchanged)."""
    with open_bundle(bundle_path) as bundle:
        fields = {k: v for k, v in bundle.manifest.items() if k not in schema.WRITER_KEYS}
        fields["confidence"] = entry
        if observer is not None:
            fields["observer"] = observer
        arrays, blobs = {}, {}
        for name in bundle.names():
            if bundle.payload(name).kind == schema.KIND_ARRAY:
                arrays[name] = np.array(bundle.array(name))
            else:
                blobs[name] = bundle.blob(name)
    write_bundle(out, fields, arrays, blobs)
