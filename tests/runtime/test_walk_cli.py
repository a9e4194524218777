"""`localize --walk`: one JSON line a step, streamed; a bad line ends the walk with its number and exit 2."""

from __future__ import annotations

import json
from pathlib import Path

from tests.runtime.conftest import run_cli

TEXT = "The pose is on top of road. The pose is north of building and tree. The pose is west of None."


def write_walk(tmp_path: Path, lines: list[str]) -> Path:
    path = tmp_path / "walk.jsonl"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_a_walk_prints_one_json_line_per_step(tmp_path: Path) -> None:
    steps = [{"text": TEXT}, {"text": TEXT, "moved_m": [20, 0]}, {"text": TEXT, "moved": "15 m north"}]
    done = run_cli("localize", "--walk", str(write_walk(tmp_path, [json.dumps(s) for s in steps])))
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in done.stdout.splitlines()]
    assert [r["step"] for r in records] == [1, 2, 3]
    assert records[2]["moved_m"] == [0.0, 15.0]
    assert all(0.0 <= r["confidence_10m"] <= 1.0 for r in records)


def test_a_bad_line_exits_2_naming_it_and_keeps_the_steps_before_it(tmp_path: Path) -> None:
    lines = [json.dumps({"text": TEXT}), json.dumps({"text": TEXT, "moved_m": [1, 1]}), "{not json"]
    done = run_cli("localize", "--walk", str(write_walk(tmp_path, lines)))
    assert done.returncode == 2
    assert "line 3" in done.stderr and "Traceback" not in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert [json.loads(line)["step"] for line in done.stdout.splitlines()] == [1, 2]


def test_a_line_that_is_not_utf8_is_refused_with_its_number_from_a_file_and_from_stdin(tmp_path: Path) -> None:
    path = tmp_path / "walk.jsonl"
    path.write_bytes(json.dumps({"text": TEXT}).encode() + b'\n{"text": "north of a building \xff"}\n')
    for args, stdin in ((("--walk", str(path)), None), (("--walk", "-"), path.read_bytes())):
        done = run_cli("localize", *args, stdin_bytes=stdin)
        assert done.returncode == 2, done.stderr
        assert done.stderr.strip() == "error: line 2: not UTF-8 text"
        assert [json.loads(line)["step"] for line in done.stdout.splitlines()] == [1]


def test_absurd_motion_and_a_step_without_text_are_refused_with_their_line(tmp_path: Path) -> None:
    for bad, word in (
        (json.dumps({"text": TEXT, "moved_m": [1e7, 0]}), "limit"),
        (json.dumps({"moved_m": [3, 0]}), "text"),
    ):
        done = run_cli("localize", "--walk", str(write_walk(tmp_path, [json.dumps({"text": TEXT}), bad])))
        assert done.returncode == 2 and "line 2" in done.stderr and word in done.stderr


def test_walk_geojson_and_answer_geojson_are_feature_collections(tmp_path: Path) -> None:
    lines = [json.dumps({"text": TEXT}), json.dumps({"text": TEXT, "moved": "20 m west"})]
    walk = run_cli("localize", "--walk", str(write_walk(tmp_path, lines)), "--geojson")
    single = run_cli("localize", TEXT, "--geojson")
    for done in (walk, single):
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout)["type"] == "FeatureCollection"


def test_text_and_walk_together_are_refused() -> None:
    done = run_cli("localize", TEXT, "--walk", "nowhere.jsonl")
    assert done.returncode == 2 and "not both" in done.stderr
