"""The paper's metrics, numpy only (shared by the build side and the on-device runtime).

Recall@K at revisit threshold eta: a hit when any of the top-K retrieved tile centres lies within eta metres of
the true position. SR@d: share of queries whose predicted position (top-1 tile centre + offset) is within d
metres. LE@p: the p-th percentile of the localization error. Recall and SR are percentages.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

RECALL_KS = (1, 5, 10)
RECALL_ETAS_M = (10.0, 25.0)
SR_THRESHOLDS_M = (5.0, 10.0, 25.0)
LE_PERCENTILES = (5.0, 10.0, 25.0)


def top_k_indices(similarity: np.ndarray, k: int) -> np.ndarray:
    """[N, Z] similarities -> [N, k] column indices, most similar first (ties: lower index first)."""
    order = np.argsort(-similarity, axis=1, kind="stable")
    return order[:, :k]


def recall_at_k(
    top_k_centres_xy: np.ndarray,
    positions_xy: np.ndarray,
    ks: Sequence[int] = RECALL_KS,
    etas_m: Sequence[float] = RECALL_ETAS_M,
) -> dict[str, float]:
    """top_k_centres_xy [N, K, 2], positions_xy [N, 2] -> {"R@k_eta{eta}m": percent}."""
    distances = np.linalg.norm(top_k_centres_xy - positions_xy[:, None, :], axis=-1)
    result = {}
    for eta in etas_m:
        within = distances <= eta
        for k in ks:
            result[f"R@{k}_eta{eta:g}m"] = 100.0 * float(within[:, :k].any(axis=1).mean())
    return result


def localization_errors_m(predicted_xy: np.ndarray, positions_xy: np.ndarray) -> np.ndarray:
    """Euclidean error in metres per query."""
    return np.linalg.norm(predicted_xy - positions_xy, axis=-1)


def success_rate(errors_m: np.ndarray, thresholds_m: Sequence[float] = SR_THRESHOLDS_M) -> dict[str, float]:
    """{"SR@{d}m": percent of errors <= d}."""
    return {f"SR@{d:g}m": 100.0 * float((errors_m <= d).mean()) for d in thresholds_m}


def localization_error_percentiles(
    errors_m: np.ndarray, percentiles: Sequence[float] = LE_PERCENTILES
) -> dict[str, float]:
    """{"LE@{p}%": p-th percentile of the error in metres} (linear interpolation, numpy's default)."""
    return {f"LE@{p:g}%": float(np.percentile(errors_m, p)) for p in percentiles}


def localization_report(
    top_k_centres_xy: np.ndarray, predicted_xy: np.ndarray, positions_xy: np.ndarray
) -> dict[str, float]:
    """All of the paper's metrics for one method on one split."""
    errors = localization_errors_m(predicted_xy, positions_xy)
    return {
        **recall_at_k(top_k_centres_xy, positions_xy),
        **success_rate(errors),
        **localization_error_percentiles(errors),
    }


def reliability(confidence: np.ndarray, correct: np.ndarray, bins: int = 10) -> dict[str, Any]:
    """Reliability table of a probability (equal-width bins: count, mean confidence, observed rate) and its
    expected calibration error (bin-count-weighted |confidence - rate|)."""
    confidence = np.asarray(confidence, dtype=np.float64)
    correct = np.asarray(correct, dtype=np.float64)
    which = np.minimum((confidence * bins).astype(np.int64), bins - 1)
    table = []
    ece = 0.0
    for b in range(bins):
        inside = which == b
        if not inside.any():
            continue
        mean_conf, rate = float(confidence[inside].mean()), float(correct[inside].mean())
        ece += inside.mean() * abs(mean_conf - rate)
        table.append(
            {
                "bin": [b / bins, (b + 1) / bins],
                "count": int(inside.sum()),
                "confidence": round(mean_conf, 4),
                "observed": round(rate, 4),
            }
        )
    return {
        "bins": table,
        "ece": round(float(ece), 4),
        "ece_if_calibrated": chance_ece(confidence, bins),
        "queries": len(confidence),
    }


def chance_ece(confidence: np.ndarray, bins: int = 10, draws: int = 200, seed: int = 0) -> float:
    """The ECE a perfectly calibrated confidence shows on this many queries by chance alone: the mean over
    `draws` of the ECE of outcomes drawn true with exactly the stated probabilities (seeded). An ECE near it
    says nothing against the calibration; a few hundred queries give 0.03-0.07 whatever the fit."""
    confidence = np.asarray(confidence, dtype=np.float64)
    if len(confidence) == 0:
        return 0.0
    rng = np.random.default_rng(seed)
    which = np.minimum((confidence * bins).astype(np.int64), bins - 1)
    counts = np.bincount(which, minlength=bins)
    conf_sum = np.bincount(which, weights=confidence, minlength=bins)
    outcomes = rng.random((draws, len(confidence))) < confidence
    hit_sum = np.stack([np.bincount(which, weights=row, minlength=bins) for row in outcomes])
    filled = counts > 0
    gap = np.abs(conf_sum[filled] - hit_sum[:, filled]) / len(confidence)
    return round(float(gap.sum(axis=1).mean()), 4)
