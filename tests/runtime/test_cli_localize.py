"""`toloc-edge localize`: pinned text and JSON output on the committed tiny bundle, stdin mode, exit codes."""

from __future__ import annotations

import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.runtime.conftest import QUERY, run_cli

SNAPSHOTS = Path(__file__).parent / "snapshots"
UPDATE_ENV = "UPDATE_SNAPSHOTS"
# What any onnxruntime >= 1.20 may change in the output (float32 sums in another order, another kernel): a score by
# 1e-4, hence a metre by 1e-3 and a degree by 1e-7 once printed at those places (one unit of the printed last
# digit, plus the float noise). Anything else (words, tile ids, counts) is exact.
SCORE_TOLERANCE = 1e-4
METRES_TOLERANCE = 2e-3
DEGREES_TOLERANCE = 2e-7
# The text output prints scores with 6 decimals, metres with 3 and degrees with 7.
TOLERANCE_BY_DECIMALS = {6: SCORE_TOLERANCE, 3: METRES_TOLERANCE, 7: DEGREES_TOLERANCE}
NUMBER = re.compile(r"-?\d+\.(\d+)")


def _snapshot(name: str, actual: str) -> str:
    """The pinned output; a missing snapshot fails. UPDATE_SNAPSHOTS=1 writes the actual output instead."""
    path = SNAPSHOTS / name
    if os.environ.get(UPDATE_ENV) == "1":
        path.parent.mkdir(exist_ok=True)
        path.write_text(actual, encoding="utf-8")
    if not path.exists():
        pytest.fail(f"no snapshot {path}: run with {UPDATE_ENV}=1 once, check the file and commit it")
    return path.read_text(encoding="utf-8")


def _tolerance_of_key(key: str) -> float:
    if key == "score":
        return SCORE_TOLERANCE
    if key.endswith("_deg"):
        return DEGREES_TOLERANCE
    if key.endswith("_m"):
        return METRES_TOLERANCE
    return 0.0


def _assert_json_matches(got: Any, want: Any, where: str = "$", tolerance: float = 0.0) -> None:
    """`got` equals the pinned `want`; a float may differ by the tolerance of its key's unit, nothing else."""
    if isinstance(want, dict):
        assert isinstance(got, dict) and sorted(got) == sorted(want), where
        for key in want:
            _assert_json_matches(got[key], want[key], f"{where}.{key}", _tolerance_of_key(key))
    elif isinstance(want, list):
        assert isinstance(got, list) and len(got) == len(want), where
        for i, (g, w) in enumerate(zip(got, want, strict=True)):
            _assert_json_matches(g, w, f"{where}[{i}]", tolerance)
    elif isinstance(want, float) and isinstance(got, float):
        assert math.isclose(got, want, rel_tol=0.0, abs_tol=tolerance), f"{where}: {got} != {want} +- {tolerance}"
    else:
        assert type(got) is type(want) and got == want, f"{where}: {got!r} != {want!r}"


def _assert_text_matches(got: str, want: str) -> None:
    """`got` equals the pinned `want` outside its decimals; a decimal may differ by its printed unit's tolerance."""
    assert NUMBER.split(got)[::2] == NUMBER.split(want)[::2]
    pairs = zip(NUMBER.finditer(got), NUMBER.finditer(want), strict=True)
    for g, w in pairs:
        tolerance = TOLERANCE_BY_DECIMALS.get(len(w.group(1)), 0.0) if len(g.group(1)) == len(w.group(1)) else -1.0
        assert abs(float(g.group()) - float(w.group())) <= tolerance, f"{g.group()} != {w.group()} +- {tolerance}"


def test_json_output_of_a_fixed_query_is_pinned(bundle_path: Path) -> None:
    done = run_cli("localize", QUERY, "--bundle", str(bundle_path), "--json", "--top-k", "5")
    assert done.returncode == 0, done.stderr
    record = json.loads(done.stdout)
    _assert_json_matches(record, json.loads(_snapshot("localize.json", done.stdout)))
    assert len(record["candidates"]) == 5 and record["tile"] == record["candidates"][0]["tile"]
    assert "timings_ms" not in record


def test_default_answer_skips_the_learned_tiles_and_is_otherwise_the_same(bundle_path: Path) -> None:
    with_tiles = json.loads(run_cli("localize", QUERY, "--bundle", str(bundle_path), "--json", "--top-k", "5").stdout)
    done = run_cli("localize", QUERY, "--bundle", str(bundle_path), "--json")
    assert done.returncode == 0, done.stderr
    record = json.loads(done.stdout)
    assert record["candidates"] == [] and record["tile"] is None and record["score"] is None
    for key in ("candidates", "tile", "score"):
        with_tiles.pop(key), record.pop(key)
    assert record == with_tiles


def test_text_output_of_a_fixed_query_is_pinned(bundle_path: Path) -> None:
    done = run_cli("localize", QUERY, "--bundle", str(bundle_path), "--top-k", "3")
    assert done.returncode == 0, done.stderr
    _assert_text_matches(done.stdout, _snapshot("localize.txt", done.stdout))
    assert "lat, lon:" in done.stdout


def test_a_missing_snapshot_fails_instead_of_being_written(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setattr(sys.modules[__name__], "SNAPSHOTS", tmp_path)
    monkeypatch.delenv(UPDATE_ENV, raising=False)
    with pytest.raises(pytest.fail.Exception, match="no snapshot"):
        _snapshot("absent.txt", "anything")
    assert not (tmp_path / "absent.txt").exists()


def test_profile_adds_every_stage_time(bundle_path: Path) -> None:
    done = run_cli("localize", QUERY, "--bundle", str(bundle_path), "--json", "--profile")
    timings = json.loads(done.stdout)["timings_ms"]
    assert set(timings) == {"hints", "tokenize", "text_graph", "retrieval", "search", "toa", "joined_graph", "total"}


def test_stdin_queries_are_answered_in_order_one_json_line_each(bundle_path: Path) -> None:
    lines = [QUERY, "The pose is north of tree.", QUERY]
    done = run_cli("localize", "-", "--bundle", str(bundle_path), "--json", stdin="\n".join(lines) + "\n")
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in done.stdout.splitlines()]
    assert len(records) == 3
    assert records[0] == records[2] and records[1]["hints"][1] == "The pose is north of tree."


def test_a_refused_stdin_line_gets_an_error_record_and_exit_2(bundle_path: Path) -> None:
    done = run_cli("localize", "-", "--bundle", str(bundle_path), "--json", stdin=f"{QUERY}\nnonsense\n")
    records = [json.loads(line) for line in done.stdout.splitlines()]
    assert done.returncode == 2
    assert "error" in records[1] and records[1]["line"] == 2 and "tile" in records[0]


@pytest.mark.parametrize("text", ["", "   ", "where am I?"])
def test_text_without_hints_exits_2_with_one_line(bundle_path: Path, text: str) -> None:
    done = run_cli("localize", text, "--bundle", str(bundle_path))
    assert done.returncode == 2
    assert done.stdout == "" and len(done.stderr.strip().splitlines()) == 1
    assert "a hint looks like" in done.stderr


def test_missing_bundle_exits_3_with_one_line(tmp_path: Path) -> None:
    done = run_cli("localize", QUERY, "--bundle", str(tmp_path / "absent.tolb"))
    assert done.returncode == 3 and len(done.stderr.strip().splitlines()) == 1


def test_corrupt_bundle_exits_3_with_one_line(bundle_path: Path, tmp_path: Path) -> None:
    raw = bytearray(bundle_path.read_bytes())
    raw[-10] ^= 0xFF
    bad = tmp_path / "bad.tolb"
    bad.write_bytes(bytes(raw))
    done = run_cli("localize", QUERY, "--bundle", str(bad))
    assert done.returncode == 3 and len(done.stderr.strip().splitlines()) == 1
    assert "Traceback" not in done.stderr


def test_not_a_bundle_exits_3(tmp_path: Path) -> None:
    bad = tmp_path / "text.tolb"
    bad.write_text("hello" * 100)
    assert run_cli("localize", QUERY, "--bundle", str(bad)).returncode == 3


def test_absent_default_bundle_names_the_fix(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from toloc_edge import shipped
    from toloc_edge.errors import BundleError

    monkeypatch.setattr(shipped, "DEFAULT_BUNDLE", tmp_path / "default.tolb")
    with pytest.raises(BundleError, match="--bundle"):
        shipped.resolve_bundle(None)


def test_bad_option_exits_2(bundle_path: Path) -> None:
    assert run_cli("localize", QUERY, "--bundle", str(bundle_path), "--top-k", "-1").returncode == 2


def test_shipped_default_bundle_is_read_by_this_runtime() -> None:
    from toloc_edge.runtime import Localizer
    from toloc_edge.shipped import DEFAULT_BUNDLE

    assert DEFAULT_BUNDLE.exists(), "the committed default bundle is missing"
    done = run_cli("localize", QUERY, "--json", "--top-k", "5")
    assert done.returncode == 0, done.stderr
    record = json.loads(done.stdout)
    assert len(record["candidates"]) == 5
    localizer = Localizer.open(DEFAULT_BUNDLE)
    half_tile_m = localizer.bundle.manifest["tile_size_m"] / 2
    inside = np.abs(localizer.centres_xy_m - [record["x_m"], record["y_m"]]).max(axis=1) <= half_tile_m
    assert inside.any(), "the answer lies off the shipped map"
    lat, lon = localizer.geo.latlon(record["answer_tile"], record["offset_m"])
    assert (lat, lon) == pytest.approx((record["lat_deg"], record["lon_deg"]), abs=DEGREES_TOLERANCE)
