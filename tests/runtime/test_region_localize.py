"""Localize over a region index: the shard that fits answers and says so, equal shards are counted together and share
the confidence, --near keeps the shards close to a point, and a missing or corrupt shard is refused by name (exit 3)
or, with --skip-bad-shards, left out and listed."""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import pytest

from tests.runtime.conftest import REPO, run_cli
from tests.runtime.test_walk import straight_walk, text_at
from toloc_edge.answer import Answer
from toloc_edge.bundle.region import read_index, write_index
from toloc_edge.grid_payload import GRID_BLOB
from toloc_edge.region_localizer import RegionLocalizer, combine_answers
from toloc_edge.region_walk import RegionWalk
from toloc_edge.runtime import Localizer
from toloc_edge.walk_path import Fused, PendingStep, Step, Tracker, WalkStep
from tools.bundle_mutations import rewrite_manifest, split_manifest

QUERY = (
    "I'm on a road. To my north there's a building; to the south a road and trees, a path to the west, and to "
    "the east a building with a street lamp."
)
HELSINKI, MONACO = (60.1716, 24.9443), (43.7375, 7.4289)
REGION_KEYS = ("shard", "shards_fitting_equally", "skipped_shards", "searched_shards")


@pytest.fixture(scope="session")
def shard_files(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two shards of one model: the Helsinki crop built by `bundle build` (with the shipped confidence fit), and
    the same map moved to Monaco's origin (its manifest rewritten), so every description fits both equally."""
    folder = tmp_path_factory.mktemp("shards")
    crop = folder / "crop.tolb"
    pbf = REPO / "tests" / "data" / "helsinki_crop.osm.pbf"
    for args in (["bundle", "build", str(pbf), "--out", str(crop)], ["bundle", "calibrate", str(crop)]):
        done = run_cli(*args, *(["--weights-from", "default"] if args[1] == "calibrate" else []))
        assert done.returncode == 0, done.stderr
    data = crop.read_bytes()
    manifest, _ = split_manifest(data)
    manifest["geo"] = {**manifest["geo"], "origin_lat_deg": MONACO[0], "origin_lon_deg": MONACO[1]}
    (folder / "far.tolb").write_bytes(rewrite_manifest(data, manifest))
    return folder


@pytest.fixture
def region(shard_files: Path, tmp_path: Path) -> Path:
    """A fresh copy of the two shards and their index (tests may break a shard)."""
    shards = [Path(shutil.copy(shard_files / name, tmp_path / name)) for name in ("crop.tolb", "far.tolb")]
    write_index(shards, tmp_path / "region.json")
    return tmp_path / "region.json"


def _json(*args: str) -> tuple[subprocess.CompletedProcess[str], dict]:
    done = run_cli("localize", QUERY, "--json", *args)
    return done, json.loads(done.stdout) if done.returncode == 0 else {}


def _corrupt_grid(path: Path) -> None:
    """Flip one byte of the shard's description grid: its manifest still matches the index, its payload does not."""
    data = bytearray(path.read_bytes())
    manifest, _ = split_manifest(bytes(data))
    entry = next(e for e in manifest["payloads"] if e["name"] == GRID_BLOB)
    data[entry["offset"] + entry["length"] // 2] ^= 0x40
    path.write_bytes(bytes(data))


def test_shards_fitting_equally_are_counted_together_and_share_the_confidence(region: Path) -> None:
    _, alone = _json("--bundle", str(region.parent / "crop.tolb"))
    done, answer = _json("--bundle", str(region))
    assert done.returncode == 0, done.stderr
    assert answer["shard"] == "crop" and answer["skipped_shards"] == []
    assert [f["shard"] for f in answer["shards_fitting_equally"]] == ["crop", "far"]
    assert [f["share"] for f in answer["shards_fitting_equally"]] == [0.5, 0.5]
    assert answer["search"]["places_fitting_equally"] == 2 * alone["search"]["places_fitting_equally"]
    assert answer["search"]["confidence_10m"] == pytest.approx(alone["search"]["confidence_10m"] / 2, abs=1e-4)
    assert (answer["lat_deg"], answer["lon_deg"]) == (alone["lat_deg"], alone["lon_deg"])
    far = answer["shards_fitting_equally"][1]
    assert abs(far["lat_deg"] - MONACO[0]) < 0.01 and answer["search"]["spread_m"] > 1e6


def test_near_keeps_one_shard_which_answers_as_its_own_bundle(region: Path) -> None:
    _, alone = _json("--bundle", str(region.parent / "far.tolb"))
    done, answer = _json("--bundle", str(region), "--near", f"{MONACO[0]},{MONACO[1]}", "--radius-km", "5")
    assert done.returncode == 0, done.stderr
    assert answer["shard"] == "far" and len(answer["shards_fitting_equally"]) == 1
    assert {k: v for k, v in answer.items() if k not in REGION_KEYS} == alone
    assert abs(answer["lat_deg"] - MONACO[0]) < 0.01


def test_a_bundle_without_an_index_answers_without_region_keys(region: Path) -> None:
    _, alone = _json("--bundle", str(region.parent / "crop.tolb"))
    assert not set(REGION_KEYS) & set(alone)


def test_near_with_no_shard_that_close_is_a_usage_error(region: Path) -> None:
    done = run_cli("localize", QUERY, "--bundle", str(region), "--near", "0,0", "--radius-km", "50")
    assert done.returncode == 2 and "no shard of" in done.stderr and "Traceback" not in done.stderr


def test_near_on_a_single_bundle_is_a_usage_error(region: Path) -> None:
    done = run_cli(
        "localize", QUERY, "--bundle", str(region.parent / "crop.tolb"), "--near", "60,24", "--radius-km", "5"
    )
    assert done.returncode == 2 and "region index" in done.stderr


@pytest.mark.parametrize("fault", ["missing", "corrupt"])
def test_a_bad_shard_is_refused_with_one_line_naming_it(region: Path, fault: str) -> None:
    far = region.parent / "far.tolb"
    far.unlink() if fault == "missing" else _corrupt_grid(far)
    done = run_cli("localize", QUERY, "--bundle", str(region))
    assert done.returncode == 3 and done.stdout == "", done.stderr
    assert done.stderr.strip().count("\n") == 0 and "shard 'far'" in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("fault", ["missing", "corrupt"])
def test_skip_bad_shards_answers_from_the_rest_and_says_so(region: Path, fault: str) -> None:
    far = region.parent / "far.tolb"
    far.unlink() if fault == "missing" else _corrupt_grid(far)
    _, alone = _json("--bundle", str(region.parent / "crop.tolb"))
    done, answer = _json("--bundle", str(region), "--skip-bad-shards")
    assert done.returncode == 0, done.stderr
    assert answer["shard"] == "crop" and answer["skipped_shards"] == ["far"]
    assert "note: skipped" in done.stderr and "shard 'far'" in done.stderr
    assert answer["search"]["confidence_10m"] == alone["search"]["confidence_10m"]


def test_shards_open_on_the_first_query_not_with_the_index(region: Path) -> None:
    with Localizer.open(region) as localizer:
        assert isinstance(localizer, RegionLocalizer)
        (region.parent / "far.tolb").unlink()  # after the open: a lazy open meets it only now
        with pytest.raises(Exception, match="shard 'far'"):
            localizer.localize(QUERY)


def test_the_shard_whose_best_description_is_most_likely_answers_alone(region: Path) -> None:
    crop, far = read_index(region).shards
    a, b = (Localizer.open(region.parent / f"{s.id}.tolb").localize(QUERY) for s in (crop, far))
    assert a.search is not None and b.search is not None
    worse = replace(b, search=replace(b.search, score=b.search.score - 0.5))
    answer = combine_answers([(crop, a), (far, worse)], (), 2)
    assert answer.region is not None and answer.region.shard == "crop" and len(answer.region.fitting) == 1
    assert answer.confidence_10m == a.confidence_10m and answer.search == a.search
    lower = replace(a, search=replace(a.search, score=a.search.score - 0.5))
    better = combine_answers([(crop, lower), (far, b)], (), 2)
    assert better.region is not None and better.region.shard == "far"


class _FakeShardLocalizer:
    """A shard's Localizer reduced to what the region's bound-first loop asks of it: a prepared query with a
    fixed bound, and an answer whose best log-likelihood is `score` (counting the calls)."""

    def __init__(self, template: Answer, bound: float, score: float) -> None:
        assert template.search is not None
        self.template, self.bound, self.score = template, bound, score
        self.answered = 0

    def prepare(self, text: str, top_k_tiles: int = 0, method: str = "search") -> SimpleNamespace:
        return SimpleNamespace(best_bound=self.bound)

    def answer(self, query: object) -> Answer:
        self.answered += 1
        assert self.template.search is not None
        return replace(self.template, search=replace(self.template.search, score=self.score))


@pytest.mark.parametrize("exhaustive", [False, True])
def test_a_shard_whose_bound_cannot_reach_the_answer_is_not_searched(region: Path, exhaustive: bool) -> None:
    template = Localizer.open(region.parent / "crop.tolb").localize(QUERY)
    shards = [replace(read_index(region).shards[0], id=name) for name in ("low", "high", "near")]
    fakes = {
        "low": _FakeShardLocalizer(template, bound=-50.0, score=-60.0),
        "high": _FakeShardLocalizer(template, bound=-5.0, score=-8.0),
        "near": _FakeShardLocalizer(template, bound=-9.0, score=-9.5),  # bound below the answer's -8
    }
    localizer = RegionLocalizer(read_index(region), shards, exhaustive=exhaustive)
    localizer._usable = lambda: [(s, fakes[s.id]) for s in shards]  # type: ignore[method-assign,assignment]
    answer = localizer.localize(QUERY)
    assert answer.region is not None and answer.region.shard == "high"
    assert [f.answered for f in fakes.values()] == ([1, 1, 1] if exhaustive else [0, 1, 0])
    assert answer.region.searched_shards == (3 if exhaustive else 1)


def test_exhaustive_gives_the_same_answer(region: Path) -> None:
    _, bounded = _json("--bundle", str(region))
    _, every = _json("--bundle", str(region), "--exhaustive")
    assert bounded == every and every["searched_shards"] == 2


def _walk_on(localizer: Localizer, steps: int) -> list[Step]:
    """A straight walk east over a shard's own grid, each step its own description, 20 m apart."""
    cells = straight_walk(localizer, steps, 10)
    return [Step(text_at(localizer, c), None if k == 0 else (20.0, 0.0)) for k, c in enumerate(cells)]


def test_a_walk_over_a_region_keeps_every_shard_that_fits_in_play(region: Path, shard_files: Path) -> None:
    # the two shards hold the same map: every step fits both as well, so each answer is half as sure as the same
    # walk on one shard alone, and says which shards are still in play
    alone = Localizer.open(shard_files / "crop.tolb")
    steps = _walk_on(alone, 4)
    expected = list(alone.track(steps))
    with RegionLocalizer.open(region) as over_region:
        first = over_region.localize(steps[0].text)
        answers = list(over_region.track(steps))
    assert [a.step for a in answers] == [1, 2, 3, 4]
    assert (answers[0].lat_deg, answers[0].lon_deg) == pytest.approx((first.lat_deg, first.lon_deg), abs=1e-9)
    assert answers[0].confidence_10m == pytest.approx(first.confidence_10m)
    for got, want in zip(answers, expected, strict=True):
        assert got.shard == "crop" and [s for s, _ in got.shard_shares] == ["crop", "far"]
        assert [share for _, share in got.shard_shares] == pytest.approx([0.5, 0.5])
        assert (got.x_m, got.y_m) == pytest.approx((want.x_m, want.y_m), abs=1e-9)
        assert got.confidence_10m == pytest.approx(want.confidence_10m / 2)
        assert got.started == want.started and not got.lost
    record = answers[-1].to_dict()
    assert record["shard"] == "crop" and [s["shard"] for s in record["shards_in_play"]] == ["crop", "far"]


def test_a_region_walk_answers_each_step_from_one_shard_only(
    region: Path, shard_files: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # every shard in play fuses the step; only the answering one runs the single search and sums up its belief
    alone = Localizer.open(shard_files / "crop.tolb")
    steps = _walk_on(alone, 3)
    answered: list[int] = []
    answer = Tracker.answer

    def counted(self: Tracker, fused: Fused) -> WalkStep:
        answered.append(fused.step.moved_m is None)
        return answer(self, fused)

    monkeypatch.setattr(Tracker, "answer", counted)
    with RegionLocalizer.open(region) as over_region:
        answers = list(over_region.track(steps))
    assert all(len(a.shard_shares) == 2 for a in answers)
    assert len(answered) == len(steps)


def test_a_region_walk_skips_the_lost_test_of_a_shard_outweighed_a_millionfold(shard_files: Path) -> None:
    # heaviest first: a lost shard leaves, the next keeps the walk, and a shard it outweighs by more than
    # 1 / SHARD_MIN_SHARE leaves without its lost test (the text over its whole map): it would leave either way
    alone = Localizer.open(shard_files / "crop.tolb")
    first = _walk_on(alone, 1)[0]
    answered = next(iter(alone.track([first])))
    finished: list[str] = []

    class Shard:
        def __init__(self, name: str, log_evidence: float, lost: bool = False) -> None:
            self.name, self.log_evidence, self.lost = name, log_evidence, lost

        def fuse_pending(self, step: Step) -> PendingStep:
            return PendingStep(self.log_evidence, lambda: self.finish(step))

        def finish(self, step: Step) -> Fused:
            finished.append(self.name)
            return Fused(step, answered.hints, True, self.lost, None, self.log_evidence, 0.0)

        def answer(self, fused: Fused) -> WalkStep:
            return answered

    walk = RegionWalk(None)  # type: ignore[arg-type]
    shards = [Shard("near", -2.0), Shard("far", -30.0), Shard("best", -1.0), Shard("jumped", 5.0, lost=True)]
    walk.walks = {shard.name: (shard, 0.0) for shard in shards}  # type: ignore[misc]
    out = walk.step(Step(first.text, (20.0, 0.0)))
    assert finished == ["jumped", "best", "near"]
    assert out.shard == "best" and [name for name, _ in out.shard_shares] == ["best", "near"]


def test_a_region_walk_step_that_fits_no_shard_starts_again_from_the_region(region: Path, shard_files: Path) -> None:
    alone = Localizer.open(shard_files / "crop.tolb")
    first, second = _walk_on(alone, 2)
    elsewhere = "The pose is on top of water. The pose is north of water. The pose is south of water."
    with RegionLocalizer.open(region) as over_region:
        walk = over_region.walk()
        walk.step(first)
        jumped = walk.step(Step(elsewhere, second.moved_m))
        again = over_region.localize(elsewhere)
    assert jumped.lost and jumped.started and jumped.step == 2
    assert (jumped.lat_deg, jumped.lon_deg) == pytest.approx((again.lat_deg, again.lon_deg), abs=1e-9)


def test_localize_walk_over_a_region_index_streams_the_shards_in_play(
    region: Path, shard_files: Path, tmp_path: Path
) -> None:
    alone = Localizer.open(shard_files / "crop.tolb")
    lines = [
        json.dumps({"text": s.text} if s.moved_m is None else {"text": s.text, "moved_m": list(s.moved_m)})
        for s in _walk_on(alone, 3)
    ]
    walk_file = tmp_path / "walk.jsonl"
    walk_file.write_text("\n".join(lines) + "\n", encoding="utf-8")
    done = run_cli("localize", "--bundle", str(region), "--walk", str(walk_file))
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in done.stdout.splitlines()]
    assert [r["step"] for r in records] == [1, 2, 3]
    assert all(r["shard"] == "crop" and len(r["shards_in_play"]) == 2 for r in records)
