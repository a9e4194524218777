"""ONNX graphs, bundle tokenizer and runtime pipeline agree with torch (tiny seeded model, real map crop)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from export.checkpoint import build_model, load_model
from export.evaluate import Database, encode_database
from export.export_bundle import build_bundle
from export.onnx_export import PARITY_TOLERANCE, ExportError, export_graphs, text_parity, toa_parity
from export.tokenizer import special_ids, train_wordlevel
from export.train_data import TileInputs
from maps.taxonomy import ALL_CLASSES
from tests.export.crop_model import SMALL, crop_dataset_and_checkpoint
from toloc_edge.bundle.graphs import check_graphs
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.metrics import top_k_indices
from toloc_edge.runtime import Localizer
from toloc_edge.token_ids import BundleTokenizer

POSITION_TOLERANCE_M = 0.01
# Rankings closer than this are float noise (ORT and torch sum in different orders); they are not compared.
SCORE_GAP = 1e-5


@pytest.fixture(scope="module")
def setup(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("parity")
    dataset, checkpoint = crop_dataset_and_checkpoint(root)
    report = build_bundle(checkpoint, root / "ds", root / "tiny.tolb", quantize="none", split="val")
    model, tokenizer, _ = load_model(checkpoint)
    queries = dataset.queries("val")
    return {"dataset": dataset, "model": model, "tokenizer": tokenizer, "bundle_path": root / "tiny.tolb",
            "report": report, "hints": [q.hints for q in queries]}  # fmt: skip


def test_export_checked_both_graphs_within_tolerance(setup: dict) -> None:
    parity = setup["report"]["parity_max_abs_diff"]
    assert set(parity["text.onnx"]) == {1, 3, 8} == set(parity["toa.onnx"])
    assert max(max(p.values()) for p in parity.values()) < PARITY_TOLERANCE


@pytest.mark.parametrize("batch", [1, 3, 8])
def test_text_graph_matches_torch_on_real_hints(setup: dict, batch: int) -> None:
    with open_bundle(setup["bundle_path"]) as bundle:
        graph = bundle.blob("text.onnx")
    ids = torch.from_numpy(setup["tokenizer"].encode(setup["hints"][:batch]))
    assert text_parity(setup["model"], graph, ids) <= PARITY_TOLERANCE


@pytest.fixture(scope="module")
def database(setup: dict) -> Database:
    model, dataset = setup["model"], setup["dataset"]
    tile_ids = dataset.tile_ids("val")
    return encode_database(model, TileInputs(dataset, tile_ids, model.cfg), dataset.tile_centres_xy[tile_ids])


@pytest.mark.parametrize("batch", [1, 3, 8])
def test_toa_graph_matches_torch_on_real_map_features(setup: dict, database: Database, batch: int) -> None:
    model = setup["model"]
    with open_bundle(setup["bundle_path"]) as bundle:
        graph = bundle.blob("toa.onnx")
    f_o = database.f_o[torch.from_numpy(np.arange(batch) * 5 % len(database.f_o))]
    with torch.no_grad():
        d_t, hints = model.encode_text(torch.from_numpy(setup["tokenizer"].encode(setup["hints"][-batch:])))
    assert toa_parity(model, graph, (d_t, hints, f_o)) <= PARITY_TOLERANCE


def test_bundle_stores_the_pe_memory_of_each_tile(setup: dict, database: Database) -> None:
    with torch.no_grad():
        want = setup["model"].pe_memory(database.f_o).numpy()
    with open_bundle(setup["bundle_path"]) as bundle:
        got = bundle.memory_f32(np.arange(want.shape[0]))
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_bundle_graphs_have_the_interface_signatures(setup: dict) -> None:
    with open_bundle(setup["bundle_path"]) as bundle:
        check_graphs(bundle)


def test_bundle_tokenizer_gives_the_training_ids(setup: dict) -> None:
    odd = ["The pose is  NORTH of building,   tree and bench.", "The pose is on top of " + "road " * 30 + "."]
    sets = [*setup["hints"], [*odd, "The pose is south of zeppelin.", "", "The pose is east of None."]]
    with open_bundle(setup["bundle_path"]) as bundle:
        tokenizer_json = bundle.blob("tokenizer.json").decode("utf-8")
        runtime = BundleTokenizer(tokenizer_json, bundle.manifest["tokenizer"])
    np.testing.assert_array_equal(runtime.encode(sets), setup["tokenizer"].encode(sets))


def _torch_pipeline(setup: dict, database: Database) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    model, dataset = setup["model"], setup["dataset"]
    centres = dataset.tile_centres_xy[dataset.tile_ids("val")]
    with torch.no_grad():
        d_t, hints = model.encode_text(torch.from_numpy(setup["tokenizer"].encode(setup["hints"])))
        scores = (d_t @ database.d_o.T).numpy()
        top = top_k_indices(scores, 5)
        offset = model.toa(d_t, hints, database.f_o[torch.from_numpy(top[:, 0])]).double().numpy()
    return top, centres[top[:, 0]] + offset, scores


def test_runtime_pipeline_gives_torch_top5_and_positions(setup: dict, database: Database) -> None:
    top, xy, scores = _torch_pipeline(setup, database)
    with open_bundle(setup["bundle_path"]) as bundle:
        localizer = Localizer(bundle, threads=1)
        got_top, _, got_xy, _ = localizer.predict_batch(setup["hints"], 5)
    ranked = -np.sort(-scores, axis=1)[:, :6]
    separated = np.all(-np.diff(ranked, axis=1) > SCORE_GAP, axis=1)
    assert separated.mean() >= 0.8, "too many near-ties to compare rankings"
    np.testing.assert_array_equal(got_top[separated], top[separated])
    assert np.abs(got_xy - xy)[got_top[:, 0] == top[:, 0]].max() < POSITION_TOLERANCE_M


def test_paragraph_models_are_refused_by_the_exporter() -> None:
    tokenizer_json = train_wordlevel(["The pose is north of tree."], 16, list(ALL_CLASSES))
    model = build_model(SMALL.with_overrides(text_fusion="paragraph"), tokenizer_json)
    with pytest.raises(ExportError, match="hints"):
        export_graphs(model, *special_ids(tokenizer_json))
