"""`evaluate --bundle`: the paper's metrics through the runtime agree with answering each query one by one."""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from export.evaluate_bundle import evaluate_bundle, read_queries
from maps.dataset import DATASET_FORMAT, DATASET_VERSION
from maps.templates import template_manifest
from toloc_edge.bench import synthetic_texts
from toloc_edge.hints import HintReader
from toloc_edge.metrics import localization_report
from toloc_edge.runtime import Localizer


def _write_dataset(root: Path, centres: np.ndarray, val_tiles: np.ndarray, count: int = 30) -> None:
    """A minimal dataset folder: meta.json, tiles.npz, queries_val.jsonl on val tiles."""
    reader = HintReader(template_manifest())
    rng = np.random.default_rng(1)
    splits = np.zeros(len(centres), dtype=np.uint8)
    splits[val_tiles] = 1
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, arr in {"centre_xy": centres, "split": splits}.items():
            with zf.open(f"{name}.npy", "w") as fh:
                np.lib.format.write_array(fh, arr)
    (root / "tiles.npz").write_bytes(buf.getvalue())
    grid = {"x_min_m": 0.0, "y_max_m": 0.0, "px_per_m": 4.0, "rows": 1, "cols": 1}
    meta = {"format": DATASET_FORMAT, "version": DATASET_VERSION, "grid": grid, "origin_lat_deg": 60.0,
            "origin_lon_deg": 25.0}  # fmt: skip
    (root / "meta.json").write_text(json.dumps(meta))
    with open(root / "queries_val.jsonl", "w") as fh:
        for i, text in enumerate(synthetic_texts(template_manifest(), count, seed=5)):
            tile = int(val_tiles[i % len(val_tiles)])
            pos = centres[tile] + rng.uniform(-12.5, 12.5, size=2)
            hints = list(reader.read(text).sentences)
            record = {"query_id": i, "tile_id": tile, "tile_centre": centres[tile].tolist(),
                      "position": pos.tolist(), "hints": hints}  # fmt: skip
            fh.write(json.dumps(record) + "\n")


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory, localizer: Localizer) -> Path:
    root = tmp_path_factory.mktemp("dataset")
    _write_dataset(root, localizer.centres_xy_m, np.arange(0, localizer.d_o.shape[0], 2))
    return root


def test_runtime_metrics_match_one_by_one_answers_on_the_split_database(dataset: Path, bundle_path: Path) -> None:
    report = evaluate_bundle(bundle_path, dataset, "val", batch=7, threads=1)
    hints, positions = read_queries(dataset, "val")
    loc = Localizer.open(bundle_path)
    mask = np.zeros(loc.d_o.shape[0], dtype=bool)
    mask[::2] = True
    loc.restrict_database(mask)
    answers = [loc.localize(" ".join(h), top_k_tiles=10) for h in hints]
    top = np.array([[c.centre_xy_m for c in a.candidates] for a in answers])
    predicted = np.array([[a.x_m, a.y_m] for a in answers])
    expected = localization_report(top, predicted, positions)
    assert report["queries"] == len(hints) and report["Z"] == int(mask.sum())
    assert report["hints_rewritten_by_reader"] == 0
    assert set(report["metrics"]) == set(expected)
    for key, value in expected.items():
        assert report["metrics"][key] == pytest.approx(value, abs=1e-3)
    assert all(a.top.tile % 2 == 0 for a in answers)


def test_missing_query_file_is_a_usage_error(tmp_path: Path, bundle_path: Path) -> None:
    from toloc_edge.errors import InputFileError

    with pytest.raises(InputFileError, match=r"meta\.json"):
        evaluate_bundle(bundle_path, tmp_path, "val")


REAL = Path(__file__).resolve().parents[1] / "data" / "runtime_tiny"


def test_reader_reproduces_every_generated_hint_of_a_real_dataset_verbatim(localizer: Localizer) -> None:
    hints, _ = read_queries(REAL, "val")
    assert all(localizer.reader.read(" ".join(h)).sentences == tuple(h) for h in hints)


def test_runtime_evaluation_of_the_real_export_covers_the_split(bundle_path: Path) -> None:
    report = evaluate_bundle(bundle_path, REAL, "val", batch=16, threads=1)
    assert report["queries"] == 48 and report["Z"] == report["bundle_tiles"] == 48
    assert report["hints_rewritten_by_reader"] == 0
    hints, positions = read_queries(REAL, "val")
    localizer = Localizer.open(bundle_path, threads=1)
    top, _, _, _ = localizer.predict_batch(hints, 10)
    centres = localizer.centres_xy_m[top]
    hits = (np.linalg.norm(centres - positions[:, None, :], axis=-1) <= 25.0).any(axis=1)
    assert report["metrics"]["R@10_eta25m"] == pytest.approx(100.0 * hits.mean(), abs=1e-3)


def test_evaluate_bundle_cli_prints_the_saved_json_less_its_per_query_lists(bundle_path: Path, tmp_path: Path) -> None:
    from tests.runtime.conftest import run_cli
    from toloc_edge.commands.output import without_per_query

    out = tmp_path / "eval.json"
    args = ["evaluate", "--bundle", str(bundle_path), "--data", str(REAL), "--split", "val"]
    done = run_cli(*args, "--json", "--out", str(out))
    assert done.returncode == 0, done.stderr
    saved = json.loads(out.read_text())
    assert json.loads(done.stdout) == without_per_query(saved)
    assert json.loads(done.stdout)["queries"] == 48 and len(saved["errors_m"]) == 48
