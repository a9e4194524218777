"""`bundle build` (onnxruntime, no torch) writes the bundle `export` (torch) writes from the same model and tiles."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest
import torch

from export.bundle_bands import GridMerger, TownMap, covering_tiles, kept_tiles
from export.bundle_build import build_town_bundle
from export.bundle_payload import description_grid_payload
from export.bundle_plan import plan_build
from export.export_bundle import build_bundle
from export.model_package import load_package_model, write_model_package
from export.onnx_export import PARITY_TOLERANCE
from export.package_reader import MAP_TOWER_GRAPH, read_model_package
from export.tower_input import histogram_batch
from maps.build import BuildOptions, build_dataset
from maps.dataset import load_dataset
from maps.osm_reader import read_osm
from maps.raster import rasterize
from tests.export.crop_model import CROP, crop_dataset_and_checkpoint
from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.errors import InputFileError
from toloc_edge.grid_payload import GRID_BLOB
from toloc_edge.runtime import Localizer

REPO = Path(__file__).resolve().parents[2]
GRID_M = 4.0
QUERIES = 200
# Rankings closer than this are float noise (ORT and torch sum in different orders); they are not compared.
SCORE_GAP = 1e-5
BAND_BUDGET = 8_000_000  # cuts the crop into 4 bands of 4 tile rows


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("bundle_build")
    _, checkpoint = crop_dataset_and_checkpoint(root)
    package = root / "package"
    write_model_package(checkpoint, package)
    build_dataset(CROP, root / "grid", BuildOptions(layout="grid", stride_m=25.0, split="whole"))
    build_bundle(package, root / "grid", root / "torch.tolb", quantize="none", rerank_grid_m=GRID_M)
    report = build_town_bundle(CROP, root / "ort.tolb", package, quantize="none", rerank_grid_m=GRID_M)
    return {"root": root, "package": package, "report": report, "dataset": load_dataset(root / "grid")}


def _rows_by_centre(centres_xy: np.ndarray) -> dict[tuple[int, int], int]:
    return {(round(x * 4), round(y * 4)): i for i, (x, y) in enumerate(centres_xy)}


@pytest.mark.parametrize("batch", [1, 3, 8])
def test_map_tower_graph_matches_torch_on_real_tiles(built: dict, batch: int) -> None:
    model, _, _ = load_package_model(built["package"])
    graph = read_model_package(built["package"]).graph(MAP_TOWER_GRAPH)
    tiles = np.stack([built["dataset"].crop_tile(t) for t in range(0, 8 * batch, 8)])
    with torch.no_grad():
        d_o, f_o = model.encode_map(torch.from_numpy(tiles))
        memory = model.pe_memory(f_o)
    session = ort.InferenceSession(graph, providers=["CPUExecutionProvider"])
    feeds = {"tower_input": histogram_batch(tiles, model.cfg.histogram_pool_px)}
    got_d_o, got_memory = session.run(["d_O", "pe_memory"], feeds)
    np.testing.assert_allclose(got_d_o, d_o.numpy(), atol=PARITY_TOLERANCE, rtol=0)
    np.testing.assert_allclose(got_memory, memory.numpy(), atol=PARITY_TOLERANCE, rtol=0)


def test_package_records_parity_of_all_three_graphs_at_each_batch(built: dict) -> None:
    parity = read_model_package(built["package"]).config["parity_max_abs_diff"]
    assert set(parity) == {"text.onnx", "toa.onnx", "map_tower.onnx"}
    assert all(set(per) == {"1", "3", "8"} for per in parity.values())


def test_bundle_build_arrays_equal_the_torch_export(built: dict) -> None:
    with open_bundle(built["root"] / "torch.tolb") as ref, open_bundle(built["root"] / "ort.tolb") as got:
        rows = _rows_by_centre(ref.array(s.TILE_CENTRES))
        mine = [rows[key] for key in _rows_by_centre(got.array(s.TILE_CENTRES))]
        assert len(mine) == got.array(s.D_O).shape[0] > 200
        np.testing.assert_allclose(got.array(s.D_O), ref.array(s.D_O)[mine], atol=1e-4, rtol=0)
        np.testing.assert_allclose(got.array(s.PE_MEMORY), ref.array(s.PE_MEMORY)[mine], atol=1e-4, rtol=0)
        np.testing.assert_array_equal(got.blob(s.TOKENIZER), ref.blob(s.TOKENIZER))
        assert got.manifest["description_grid"] == ref.manifest["description_grid"]
        assert got.blob(GRID_BLOB) == ref.blob(GRID_BLOB)
        assert got.manifest["templates"] == ref.manifest["templates"]
        assert got.manifest["geo"] == ref.manifest["geo"]


def test_bundle_build_gives_the_torch_exports_top5(built: dict) -> None:
    ref, got = Localizer.open(built["root"] / "torch.tolb"), Localizer.open(built["root"] / "ort.tolb")
    rows = _rows_by_centre(ref.centres_xy_m)
    mine = np.array([rows[key] for key in _rows_by_centre(got.centres_xy_m)])
    ref.restrict_database(np.isin(np.arange(len(ref.centres_xy_m)), mine))
    queries = built["dataset"].queries("test")[:QUERIES]
    assert len(queries) == QUERIES
    compared = 0
    for query in queries:
        text = " ".join(query.hints)
        a, b = ref.localize(text, top_k_tiles=6), got.localize(text, top_k_tiles=6)
        scores = np.array([c.score for c in a.candidates])
        if np.abs(np.diff(scores)).min() < SCORE_GAP:
            continue
        compared += 1
        assert [int(mine.tolist().index(c.tile)) for c in a.candidates[:5]] == [c.tile for c in b.candidates[:5]]
        np.testing.assert_allclose([c.score for c in b.candidates], scores, atol=1e-5)
    assert compared >= 0.9 * QUERIES


def test_a_bundle_of_another_model_has_no_confidence_fit_until_calibrated(built: dict) -> None:
    assert built["report"]["confidence"] is None  # the shipped fit belongs to the shipped model's search
    with open_bundle(built["root"] / "ort.tolb") as bundle:
        assert "confidence" not in bundle.manifest


def test_empty_windows_are_skipped_and_counted(built: dict) -> None:
    report = built["report"]
    with open_bundle(built["root"] / "ort.tolb") as bundle:
        skipped = bundle.manifest["export"]["skipped_tiles"]
        kept = bundle.array(s.D_O).shape[0]
    assert kept == report["tiles_kept"] and kept + skipped == report["tiles_in_layout"]
    assert report["bands"] == 1


def test_a_denser_grid_equals_the_torch_export_of_the_same_layout(built: dict, tmp_path: Path) -> None:
    build_dataset(CROP, tmp_path / "grid12", BuildOptions(layout="grid", stride_m=12.5, split="whole"))
    build_bundle(built["package"], tmp_path / "grid12", tmp_path / "torch12.tolb", quantize="none", rerank_grid_m=0)
    report = build_town_bundle(
        CROP, tmp_path / "ort12.tolb", built["package"], quantize="none", rerank_grid_m=0, stride_m=12.5
    )
    assert report["tiles_kept"] > 3 * built["report"]["tiles_kept"]
    with open_bundle(tmp_path / "torch12.tolb") as ref, open_bundle(tmp_path / "ort12.tolb") as got:
        assert got.manifest["export"]["tile_layout"]["stride_m"] == 12.5
        centres = got.array(s.TILE_CENTRES)
        assert np.isclose(np.diff(np.unique(centres[:, 0])), 12.5).all()
        rows = _rows_by_centre(ref.array(s.TILE_CENTRES))
        mine = [rows[key] for key in _rows_by_centre(centres)]
        np.testing.assert_allclose(got.array(s.D_O), ref.array(s.D_O)[mine], atol=1e-4, rtol=0)
        np.testing.assert_allclose(got.array(s.PE_MEMORY), ref.array(s.PE_MEMORY)[mine], atol=1e-4, rtol=0)


def test_a_denser_grid_keeps_the_default_tiles_and_the_search_cells(built: dict, tmp_path: Path) -> None:
    build_town_bundle(
        CROP, tmp_path / "ort12.tolb", built["package"], quantize="none", rerank_grid_m=GRID_M, stride_m=12.5
    )
    with open_bundle(built["root"] / "ort.tolb") as default, open_bundle(tmp_path / "ort12.tolb") as dense:
        assert dense.blob(GRID_BLOB) == default.blob(GRID_BLOB)
        assert dense.manifest["description_grid"] == default.manifest["description_grid"]
        rows = _rows_by_centre(dense.array(s.TILE_CENTRES))
        mine = [rows[key] for key in _rows_by_centre(default.array(s.TILE_CENTRES))]
        np.testing.assert_array_equal(dense.array(s.D_O)[mine], default.array(s.D_O))


def test_a_stride_that_does_not_divide_the_window_is_one_line_and_exit_2(tmp_path: Path) -> None:
    done = _cli_without_torch("bundle", "build", str(CROP), "--out", str(tmp_path / "x.tolb"), "--grid-stride-m", "10")
    assert done.returncode == 2 and "--grid-stride-m" in done.stderr and done.stderr.strip().count("\n") == 0


def test_training_can_start_from_a_model_package_with_its_weights(built: dict) -> None:
    from export.checkpoint import model_from_checkpoint

    model, tokenizer_json = model_from_checkpoint(built["package"])
    packaged, tokenizer, _ = load_package_model(built["package"])
    assert tokenizer_json == tokenizer.json
    for name, tensor in packaged.state_dict().items():
        assert torch.equal(model.state_dict()[name], tensor), name


def test_export_without_a_checkpoint_uses_the_shipped_package(built: dict, tmp_path: Path) -> None:
    build_bundle(None, built["root"] / "grid", tmp_path / "shipped.tolb", rerank_grid_m=0.0)
    with open_bundle(tmp_path / "shipped.tolb") as bundle:
        assert bundle.manifest["model_config"] == read_model_package().config["model_config"]


def test_an_altered_package_file_is_refused(built: dict, tmp_path: Path) -> None:
    copy = tmp_path / "package"
    copy.mkdir()
    for path in built["package"].iterdir():
        (copy / path.name).write_bytes(path.read_bytes())
    graph = bytearray((copy / MAP_TOWER_GRAPH).read_bytes())
    graph[-1] ^= 1
    (copy / MAP_TOWER_GRAPH).write_bytes(bytes(graph))
    with pytest.raises(InputFileError, match="sha256"):
        read_model_package(copy)


_BLOCKED = ("torch", "open_clip", "torchvision", "onnx", "onnxscript")
_NO_TORCH = f"""
import importlib.abc, json, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {_BLOCKED!r}:
            raise ModuleNotFoundError(f"blocked for this test: {{name}}")
        return None
sys.meta_path.insert(0, Block())
from toloc_edge.cli import main
sys.argv = ["toloc-edge", *sys.argv[1:]]
main()
"""


def _cli_without_torch(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", _NO_TORCH, *args], capture_output=True, text=True, cwd=REPO, check=False, timeout=300
    )


def test_bundle_build_runs_with_torch_unimportable(built: dict, tmp_path: Path) -> None:
    out = tmp_path / "crop.tolb"
    done = _cli_without_torch("bundle", "build", str(CROP), "--out", str(out), "--model", str(built["package"]))
    assert done.returncode == 0, done.stderr
    assert "estimate:" in done.stderr and json.loads(done.stdout)["tiles_kept"] > 200
    assert _cli_without_torch("localize", "The pose is on top of road.", "--bundle", str(out)).returncode == 0


def test_a_file_that_is_not_osm_is_one_line_and_exit_2(built: dict, tmp_path: Path) -> None:
    fake = tmp_path / "town.osm.pbf"
    fake.write_bytes(b"this is not an OSM file\n" * 10)
    done = _cli_without_torch("bundle", "build", str(fake), "--out", str(tmp_path / "x.tolb"))
    assert done.returncode == 2 and done.stderr.strip().count("\n") == 0 and "OSM" in done.stderr


def test_an_extract_with_nothing_typed_is_one_line_and_exit_2(built: dict, tmp_path: Path) -> None:
    osm = tmp_path / "empty.osm"
    osm.write_text(
        '<?xml version="1.0"?><osm version="0.6"><bounds minlat="60.0" minlon="24.0" maxlat="60.001" '
        'maxlon="24.001"/><node id="1" lat="60.0005" lon="24.0005" version="1"><tag k="name" v="x"/></node></osm>'
    )
    done = _cli_without_torch("bundle", "build", str(osm), "--out", str(tmp_path / "x.tolb"))
    assert done.returncode == 2 and "taxonomy" in done.stderr and done.stderr.strip().count("\n") == 0


def test_a_build_beyond_the_memory_limit_is_refused_with_its_size(built: dict, tmp_path: Path) -> None:
    done = _cli_without_torch("bundle", "build", str(CROP), "--out", str(tmp_path / "x.tolb"), "--max-memory-gb", "0.1")
    assert done.returncode == 2 and "GiB" in done.stderr and "extract" in done.stderr
    assert not (tmp_path / "x.tolb").exists()


@pytest.mark.parametrize(("stride_m", "bands"), [(25.0, 4), (12.5, 4)])
def test_bands_merge_into_the_one_piece_tiles_and_description_grid(stride_m: float, bands: int) -> None:
    osm = read_osm(CROP)
    plan = plan_build(osm, GRID_M, tile_bytes=30_000, budget_bytes=BAND_BUDGET, stride_m=stride_m)
    assert len(plan.bands) == bands
    whole = TownMap(rasterize(osm.elements, plan.grid), plan.grid, osm.frame)
    kept = kept_tiles(whole, plan, 0, len(plan.centres_xy))
    want = description_grid_payload(whole, GRID_M, plan.centres_xy[kept[plan.covering[kept]]])
    merger, own = GridMerger.over(plan.grid, GRID_M, plan), []
    for band in plan.bands:
        row0 = round((plan.grid.y_max_m - band.grid.y_max_m) * plan.grid.px_per_m)
        col0 = round((band.grid.x_min_m - plan.grid.x_min_m) * plan.grid.px_per_m)
        block = whole.raster[:, row0 : row0 + band.grid.rows, col0 : col0 + band.grid.cols]
        town = TownMap(np.ascontiguousarray(block), band.grid, osm.frame)
        own.append(kept_tiles(town, plan, band.row0, band.row1))
        merger.add_band(town, band, plan.centres_xy[covering_tiles(town, plan, band)])
    np.testing.assert_array_equal(np.concatenate(own), kept)
    assert merger.payload() == want


def _sparse_osm(path: Path) -> Path:
    """A 0.6 x 0.6 km extract holding one small building in its south-west and one tree in its north-east."""
    nodes = [(1, 60.0003, 24.0003), (2, 60.0003, 24.0005), (3, 60.0004, 24.0005), (4, 60.0004, 24.0003)]
    xml = ['<?xml version="1.0"?><osm version="0.6">']
    xml.append('<bounds minlat="60.0" minlon="24.0" maxlat="60.0054" maxlon="24.0108"/>')
    xml += [f'<node id="{i}" lat="{lat}" lon="{lon}" version="1"/>' for i, lat, lon in nodes]
    xml.append('<node id="5" lat="60.0050" lon="24.0100" version="1"><tag k="natural" v="tree"/></node>')
    refs = "".join(f'<nd ref="{i}"/>' for i in (1, 2, 3, 4, 1))
    xml.append(f'<way id="10" version="1">{refs}<tag k="building" v="yes"/></way></osm>')
    path.write_text("".join(xml))
    return path


def test_a_sparse_extract_costs_what_its_mapped_part_costs(built: dict, tmp_path: Path) -> None:
    osm = _sparse_osm(tmp_path / "sparse.osm")
    report = build_town_bundle(osm, tmp_path / "sparse.tolb", built["package"], rerank_grid_m=GRID_M)
    assert report["tiles_in_layout"] > 400
    assert 0 < report["tiles_kept"] <= report["tiles_estimated"] <= 20
    with open_bundle(tmp_path / "sparse.tolb") as bundle:
        assert bundle.array(s.D_O).shape[0] == report["tiles_kept"]
