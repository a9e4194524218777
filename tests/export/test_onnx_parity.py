"""ONNX graphs, bundle tokenizer and runtime pipeline agree with torch (tiny seeded model, real map crop)."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest
import torch

from export.checkpoint import build_model, load_model
from export.evaluate import Database, encode_database
from export.export_bundle import build_bundle
from export.onnx_export import PARITY_TOLERANCE, ExportError, export_graphs
from export.tokenizer import special_ids, train_wordlevel
from export.train_data import TileInputs
from maps.taxonomy import ALL_CLASSES
from tests.export.crop_model import SMALL, crop_dataset_and_checkpoint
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
    build_bundle(checkpoint, root / "ds", root / "tiny.tolb", quantize="none", split="val")
    model, tokenizer, _ = load_model(checkpoint)
    queries = dataset.queries("val")
    return {"dataset": dataset, "model": model, "tokenizer": tokenizer, "bundle_path": root / "tiny.tolb",
            "hints": [q.hints for q in queries]}  # fmt: skip


def _bundle_session(setup: dict, name: str) -> ort.InferenceSession:
    with open_bundle(setup["bundle_path"]) as bundle:
        graph = bundle.blob(name)
    return ort.InferenceSession(graph, providers=["CPUExecutionProvider"])


@pytest.mark.parametrize("batch", [1, 3, 8])
def test_text_graph_matches_torch_on_real_hints(setup: dict, batch: int) -> None:
    ids = setup["tokenizer"].encode(setup["hints"][:batch])
    with torch.no_grad():
        d_t, hints = setup["model"].encode_text(torch.from_numpy(ids))
    got_d_t, got_hints = _bundle_session(setup, "text.onnx").run(["d_T", "hint_tokens"], {"token_ids": ids})
    np.testing.assert_allclose(got_d_t, d_t.numpy(), atol=PARITY_TOLERANCE, rtol=0)
    np.testing.assert_allclose(got_hints, hints.numpy(), atol=PARITY_TOLERANCE, rtol=0)


@pytest.fixture(scope="module")
def database(setup: dict) -> Database:
    model, dataset = setup["model"], setup["dataset"]
    tile_ids = dataset.tile_ids("val")
    return encode_database(model, TileInputs(dataset, tile_ids, model.cfg), dataset.tile_centres_xy[tile_ids])


@pytest.mark.parametrize("batch", [1, 3, 8])
def test_toa_graph_matches_torch_on_real_map_features(setup: dict, database: Database, batch: int) -> None:
    model = setup["model"]
    f_o = database.f_o[torch.from_numpy(np.arange(batch) * 5 % len(database.f_o))]
    with torch.no_grad():
        d_t, hints = model.encode_text(torch.from_numpy(setup["tokenizer"].encode(setup["hints"][-batch:])))
        want = model.toa(d_t, hints, f_o).numpy()
        memory = model.pe_memory(f_o).numpy()
    feeds = {"d_T": d_t.numpy(), "hint_tokens": hints.numpy(), "memory": memory}
    (got,) = _bundle_session(setup, "toa.onnx").run(["offset_m"], feeds)
    np.testing.assert_allclose(got, want, atol=PARITY_TOLERANCE, rtol=0)


def test_bundle_stores_the_pe_memory_of_each_tile(setup: dict, database: Database) -> None:
    with torch.no_grad():
        want = setup["model"].pe_memory(database.f_o).numpy()
    with open_bundle(setup["bundle_path"]) as bundle:
        got = bundle.memory_f32(np.arange(want.shape[0]))
    np.testing.assert_allclose(got, want, atol=1e-5)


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
