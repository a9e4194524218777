"""The paper's metrics against values computed by hand on a toy case."""

from __future__ import annotations

import numpy as np
import pytest

from toloc_edge.metrics import (
    chance_ece,
    localization_error_percentiles,
    localization_report,
    recall_at_k,
    reliability,
    success_rate,
    top_k_indices,
)

# Three queries at the origin-ish; top-3 tile centres for each.
POSITIONS = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 50.0]])
TOP_CENTRES = np.array(
    [
        [[8.0, 0.0], [30.0, 0.0], [0.0, 0.0]],  # 8 m: hit at eta 10 and 25 from K=1
        [[150.0, 0.0], [120.0, 0.0], [105.0, 0.0]],  # 50, 20, 5 m: eta 25 hit at K=2, eta 10 at K=3
        [[0.0, 90.0], [0.0, 80.0], [0.0, 10.0]],  # 40, 30, 40 m: never a hit
    ]
)


def test_recall_counts_a_hit_when_any_top_k_centre_is_within_eta() -> None:
    recall = recall_at_k(TOP_CENTRES, POSITIONS, ks=(1, 2, 3), etas_m=(10.0, 25.0))
    assert recall["R@1_eta10m"] == pytest.approx(100 / 3)
    assert recall["R@2_eta10m"] == pytest.approx(100 / 3)
    assert recall["R@3_eta10m"] == pytest.approx(200 / 3)
    assert recall["R@1_eta25m"] == pytest.approx(100 / 3)
    assert recall["R@2_eta25m"] == pytest.approx(200 / 3)
    assert recall["R@3_eta25m"] == pytest.approx(200 / 3)


def test_success_rate_and_error_percentiles_match_hand_values() -> None:
    errors = np.array([1.0, 4.0, 6.0, 12.0, 30.0])
    assert success_rate(errors) == {"SR@5m": 40.0, "SR@10m": 60.0, "SR@25m": 80.0}
    # numpy linear interpolation: position p/100 * (n - 1) = 0.2, 0.4, 1.0 in the sorted errors
    le = localization_error_percentiles(errors)
    assert le["LE@5%"] == pytest.approx(1.0 + 0.2 * 3.0)
    assert le["LE@10%"] == pytest.approx(1.0 + 0.4 * 3.0)
    assert le["LE@25%"] == pytest.approx(4.0)


def test_report_uses_top1_prediction_for_localization() -> None:
    predicted = TOP_CENTRES[:, 0, :]  # PR only: the top-1 tile centre
    report = localization_report(TOP_CENTRES, predicted, POSITIONS)
    # errors 8, 50, 40 m
    assert report["SR@5m"] == 0.0
    assert report["SR@10m"] == pytest.approx(100 / 3)
    assert report["SR@25m"] == pytest.approx(100 / 3)
    assert report["LE@25%"] == pytest.approx(8.0 + 0.5 * 32.0)
    assert report["R@10_eta25m"] == pytest.approx(200 / 3)


def test_top_k_orders_by_similarity_then_index() -> None:
    similarity = np.array([[0.1, 0.9, 0.5, 0.9], [0.3, 0.2, 0.1, 0.0]])
    assert top_k_indices(similarity, 3).tolist() == [[1, 3, 2], [0, 1, 2]]


def test_the_chance_ece_is_what_a_calibrated_confidence_shows_and_falls_with_the_queries() -> None:
    rng = np.random.default_rng(7)
    confidence = rng.random(4000)
    calibrated = [reliability(confidence[:n], rng.random(n) < confidence[:n]) for n in (200, 4000)]
    small, large = (r["ece_if_calibrated"] for r in calibrated)
    assert large < small / 2  # about 1 / sqrt(n)
    for report in calibrated:
        assert abs(report["ece"] - report["ece_if_calibrated"]) < 2 * report["ece_if_calibrated"]
    # a confidence that is always 0 or 1 and right: nothing left to chance
    assert chance_ece(np.array([0.0, 1.0, 1.0])) == 0.0
