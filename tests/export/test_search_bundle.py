"""A bundle exported with a description grid: the grid is the generator's output, the search uses it, and its
10 m confidence is fitted and stored."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import onnxruntime as ort
import pytest

from export.calibrate import calibrate_bundle, copy_confidence, fit_logistic, write_with_confidence
from export.evaluate_bundle import evaluate_bundle, read_queries
from export.export_bundle import build_bundle
from maps.oracle import dataset_listing, describe_positions
from tests.export.crop_model import crop_dataset_and_checkpoint
from toloc_edge.bundle import schema
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.grid_payload import GRID_BLOB, index_of_grid
from toloc_edge.hint_match import list_keys
from toloc_edge.place_search import PRIOR_OFF_TEMPERATURE
from toloc_edge.runtime import Localizer, confidence_features

GRID_M = 4.0


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("search")
    dataset, checkpoint = crop_dataset_and_checkpoint(root)
    build_bundle(checkpoint, root / "ds", root / "tiny.tolb", split="all", rerank_grid_m=GRID_M)
    return {"dataset": dataset, "bundle": root / "tiny.tolb", "data_dir": root / "ds", "root": root}


def _count_graph_runs(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """[n]: how many onnxruntime graph runs there have been since this call (whatever path the runtime took)."""
    runs, real_run = [0], ort.InferenceSession.run

    def counted(self: ort.InferenceSession, *args: object, **kwargs: object) -> object:
        runs[0] += 1
        return real_run(self, *args, **kwargs)

    monkeypatch.setattr(ort.InferenceSession, "run", counted)
    return runs


def test_bundle_grid_holds_the_generators_descriptions_at_candidate_cells(exported: dict) -> None:
    with open_bundle(exported["bundle"]) as bundle:
        spec = bundle.manifest["description_grid"]
        index = index_of_grid(bundle.blob(GRID_BLOB), spec)
        centres = bundle.array("tile_centres_xy")
    desc_of_cell = np.full(spec["rows"] * spec["cols"], -1)
    desc_of_cell[index.cells] = np.repeat(np.arange(index.descriptions), np.diff(index.starts))
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(0, spec["rows"], 300), rng.integers(0, spec["cols"], 300)
    xy = np.stack([spec["x_min_m"] + (cols + 0.5) * GRID_M, spec["y_max_m"] - (rows + 0.5) * GRID_M], axis=1)
    inside = (np.abs(xy[:, None, :] - centres[None, :, :]).max(axis=-1) <= 25.0).any(axis=1)
    desc = desc_of_cell[rows * spec["cols"] + cols]
    candidate = desc >= 0
    assert candidate.sum() > 10 and not candidate[~inside].any()
    ds = exported["dataset"]
    expected = describe_positions(ds, xy[candidate], dataset_listing(ds))
    stored = index.description_codes(desc[candidate])  # [n, 5, S]
    assert np.array_equal(list_keys(stored), list_keys(expected))


def test_search_over_the_bundle_finds_most_queries_within_ten_metres(exported: dict) -> None:
    queries = exported["dataset"].queries("val")
    with open_bundle(exported["bundle"]) as bundle:
        localizer = Localizer(bundle, threads=1)
        errors = [
            np.hypot(*np.subtract(localizer.localize(" ".join(q.hints)).search.position_xy, q.position_xy))
            for q in queries
        ]
    assert np.mean(np.asarray(errors) <= 10.0) >= 0.5


def test_the_model_runs_only_for_ties_and_the_answers_equal_those_with_it_always_run(
    exported: dict, monkeypatch: pytest.MonkeyPatch
) -> None:
    queries = exported["dataset"].queries("val")
    graph_runs = _count_graph_runs(monkeypatch)
    with open_bundle(exported["bundle"]) as bundle:
        localizer = Localizer(bundle, threads=1)
        ties = 0
        for q in queries:
            text = " ".join(q.hints)
            before = graph_runs[0]
            lazy = localizer.localize(text)
            ran_model = graph_runs[0] > before
            eager = localizer.localize(text, top_k_tiles=3)
            assert lazy.search is not None and lazy.search == eager.search
            assert (lazy.x_m, lazy.y_m, lazy.confidence_10m) == (eager.x_m, eager.y_m, eager.confidence_10m)
            tied = lazy.search.place_count > 1
            ties += tied
            assert ran_model == tied and lazy.candidates == ()
            assert lazy.search.picked_by in ({"learned prior"} if tied else {"only place", "posterior mass"})
    assert 0 < ties < len(queries)


def test_a_prior_fitted_off_never_runs_the_model_and_the_largest_tied_place_wins(
    exported: dict, monkeypatch: pytest.MonkeyPatch
) -> None:
    queries = exported["dataset"].queries("val")
    graph_runs = _count_graph_runs(monkeypatch)
    with open_bundle(exported["bundle"]) as bundle:
        localizer = Localizer(bundle, threads=1)
        localizer.prior_temperature = PRIOR_OFF_TEMPERATURE
        for q in queries:
            answer = localizer.localize(" ".join(q.hints))
            assert graph_runs == [0] and answer.search is not None
            assert answer.search == localizer.find(localizer.reader.read(" ".join(q.hints)), None)
            tied = answer.search.place_count > 1
            assert answer.search.picked_by in ({"posterior mass"} if tied else {"only place", "posterior mass"})


def test_cli_says_which_answered_and_how_ambiguous_and_method_toa_is_the_papers_path(exported: dict) -> None:
    text = " ".join(exported["dataset"].queries("val")[0].hints)
    base = [sys.executable, "-m", "toloc_edge", "localize", text, "--bundle", str(exported["bundle"]), "--json"]
    on = json.loads(subprocess.run(base, capture_output=True, text=True, check=True, timeout=60).stdout)
    off = json.loads(
        subprocess.run([*base, "--method", "toa"], capture_output=True, text=True, check=True, timeout=60).stdout
    )
    assert on["answered_by"] == "search" and on["search"]["places_fitting_equally"] >= 1
    assert on["search"]["places"][0]["lat_deg"] == pytest.approx(on["lat_deg"], abs=1e-6)
    assert off["answered_by"] == "toa" and "search" not in off


def test_logistic_fit_recovers_a_known_rule() -> None:
    rng = np.random.default_rng(0)
    x = np.stack([np.ones(4000), rng.normal(size=4000)], axis=1)
    y = rng.random(4000) < 1.0 / (1.0 + np.exp(-(0.5 - 2.0 * x[:, 1])))
    w = fit_logistic(x, y)
    assert abs(w[0] - 0.5) < 0.2 and abs(w[1] + 2.0) < 0.3


def test_calibrated_bundle_reports_a_confidence_and_its_reliability(exported: dict) -> None:
    out = exported["root"] / "calibrated.tolb"
    observers = ("full", "casual")
    report = calibrate_bundle(exported["bundle"], exported["data_dir"], "train", out, select_split="val",
                              observers=observers)  # fmt: skip
    assert report["confidence"]["features"] == list(schema.CONFIDENCE_FEATURES)
    assert len(report["confidence"]["weights"]) == 8 and report["confidence"]["observers"] == list(observers)
    assert report["confidence"]["temperature_chosen_on"]["split"] == "val"
    assert report["confidence"]["fitted_on"]["split"] == "train"
    # The bias is not regularized, so on the queries it was fitted on the mean confidence is the share within 10 m.
    tables = [
        evaluate_bundle(out, exported["data_dir"], "train", threads=1, method="search", observer=o)["calibration_10m"]
        for o in observers
    ]
    queries = sum(t["queries"] for t in tables)
    mean_confidence = sum(b["count"] * b["confidence"] for t in tables for b in t["bins"]) / queries
    assert queries == report["confidence"]["fitted_on"]["queries"]
    assert mean_confidence == pytest.approx(report["fit_share_within_10m"], abs=1e-3)
    copied = exported["root"] / "copied.tolb"
    styled = exported["root"] / "styled.tolb"
    with open_bundle(out) as bundle:
        styles = dict(bundle.manifest["observer"])
    styles["styles"] = [{**styles["styles"][0], "shuffle": 0.5}]  # a fit made for other styles than the target's
    write_with_confidence(out, report["confidence"], styled, styles)
    copy_confidence(styled, exported["bundle"], copied)
    with open_bundle(copied) as bundle:
        assert bundle.manifest["confidence"] == report["confidence"]
        assert bundle.manifest["observer"] == styles  # the fit travels with the likelihood it was made for
    # a bundle calibrated before the fit knew how much a text names (the first five), or before it knew the terse
    # speaker (the first seven), keeps its confidence
    hints, _ = read_queries(exported["data_dir"], "train", None, 1)
    for names in (schema.SHORT_CONFIDENCE_FEATURES, schema.NAMED_CONFIDENCE_FEATURES):
        older = {
            **report["confidence"],
            "features": list(names),
            "weights": report["confidence"]["weights"][: len(names)],
        }
        write_with_confidence(exported["bundle"], older, exported["root"] / "older.tolb")
        answer = Localizer.open(exported["root"] / "older.tolb").localize(" ".join(hints[0]))
        assert answer.search is not None
        expected = 1.0 / (
            1.0 + np.exp(-(np.array(older["weights"]) @ confidence_features(answer.search)[: len(names)]))
        )
        assert answer.confidence_10m == pytest.approx(expected)


@pytest.mark.parametrize("oracle", [False, True])
def test_walks_are_scored_after_each_step_and_their_first_step_answers_as_localize(
    exported: dict, oracle: bool
) -> None:
    from export.evaluate_walks import evaluate_walks

    report = evaluate_walks(exported["bundle"], exported["data_dir"], "train", 3, steps=2, oracle=oracle)
    assert report["walks"] == 3 and sorted(report["after_steps"]) == ["1", "2"]
    assert report["single_query"]["first_step_equal"]
    assert report["scored_with"] == ("the true observer (oracle)" if oracle else "the bundle's observer styles")
    assert np.asarray(report["errors_m"]).shape == (3, 2)


def test_oracle_walks_need_a_bundle(exported: dict) -> None:
    run = subprocess.run(
        [sys.executable, "-m", "toloc_edge", "oracle", str(exported["data_dir"]), "--walks", "2"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 2 and "--walks needs --bundle" in run.stderr
    assert "Traceback" not in run.stderr
