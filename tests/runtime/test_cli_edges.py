"""A new user's rough edges on the command line: --out refused up front or required, the shipped bundle named
`default` anywhere, choices listed in --help, text answers that say what they know (singular, outside a tile,
a partial match), --debug tracebacks, train's refusals, and causes that reach the user's line."""

from __future__ import annotations

import contextlib
import io
import shutil
import subprocess
import sys
from pathlib import Path

import click
import pytest
import typer

from tests.runtime.conftest import QUERY, REPO, run_cli
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.bundle.schema import MEMORY_STORAGE
from toloc_edge.cli import build_app, main
from toloc_edge.commands import runtime_cmd
from toloc_edge.errors import BundleError, UserError
from toloc_edge.shipped import DEFAULT_BUNDLE

CROP = REPO / "tests" / "data" / "helsinki_crop.osm.pbf"
TINY_DATA = REPO / "tests" / "data" / "runtime_tiny"
README_QUERY = (
    "The pose is on top of road. The pose is north of building. The pose is south of road and tree. "
    "The pose is west of path. The pose is east of building and street lamp."
)


def _main(*args: str) -> tuple[int, str, str]:
    """(exit code, stdout, stderr) of `toloc-edge ARGS` through main() in this process."""
    argv, out, err = sys.argv, io.StringIO(), io.StringIO()
    sys.argv = ["toloc-edge", *args]
    code = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            main()
    except SystemExit as exc:
        code = int(exc.code or 0)
    finally:
        sys.argv = argv
    return code, out.getvalue(), err.getvalue()


def _option(path: list[str], name: str) -> click.Parameter:
    node = typer.main.get_command(build_app())
    for part in path:
        node = node.commands[part]  # type: ignore[attr-defined]
    return next(p for p in node.params if p.name == name)


@pytest.mark.parametrize("out", ["missing_dir/x.tolb", "."])
def test_bundle_build_refuses_an_out_it_cannot_write_before_building(tmp_path: Path, out: str) -> None:
    target = tmp_path / out
    done = run_cli("bundle", "build", str(CROP), "--out", str(target))
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("error: --out ") and len(done.stderr.splitlines()) == 1
    assert not (tmp_path / "missing_dir").exists()


@pytest.mark.parametrize("verb", [["model", "package", "best.pt"], ["report", "--results", "nowhere"]])
def test_model_package_and_report_need_an_out_and_never_default_to_the_repository(verb: list[str]) -> None:
    assert _option(verb[:-2] if verb[0] == "report" else verb[:-1], "out").required
    code, _, err = _main(*verb)
    assert code == 2 and "Missing option '--out'" in err


def test_calibrate_takes_the_shipped_fit_by_the_word_default_from_any_folder(tmp_path: Path) -> None:
    town, out = tmp_path / "town.tolb", tmp_path / "calibrated.tolb"
    shutil.copyfile(DEFAULT_BUNDLE, town)
    cli = [sys.executable, "-c", "from toloc_edge.cli import main; main()"]
    cmd = [*cli, "bundle", "calibrate", town.name, "--weights-from", "default", "--out", out.name]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path, check=False, timeout=120)
    assert done.returncode == 0, done.stderr
    with open_bundle(out) as mine, open_bundle(DEFAULT_BUNDLE) as shipped:
        assert mine.manifest["confidence"] == shipped.manifest["confidence"]


CHOICES = [
    (["localize"], "method", ("search", "toa")),
    (["evaluate"], "method", ("search", "toa", "hints")),
    (["bundle", "build"], "quantize", MEMORY_STORAGE),
    (["export"], "quantize", MEMORY_STORAGE),
    (["maps", "build"], "layout", ("trajectory", "grid")),
    (["maps", "build"], "split", ("regions", "whole")),
]


@pytest.mark.parametrize(("path", "name", "choices"), CHOICES)
def test_free_text_options_are_choices_listed_in_help(path: list[str], name: str, choices: tuple[str, ...]) -> None:
    param = _option(path, name)
    assert isinstance(param.type, click.Choice) and tuple(param.type.choices) == tuple(choices)
    code, help_text, _ = _main(*path, "-h")
    assert code == 0 and "|".join(choices) in "".join(help_text.split())


def test_the_cli_methods_are_the_runtimes() -> None:
    from toloc_edge.runtime import METHODS

    assert runtime_cmd.METHOD_CHOICES == METHODS


def test_a_bad_choice_is_refused_before_any_work() -> None:
    code, _, err = _main("maps", "build", "no_such.osm.pbf", "--out", "x", "--layout", "grids")
    assert code == 2 and "Invalid value for '--layout'" in err


def test_a_description_no_place_fully_shows_reads_as_the_most_likely_not_as_a_fit() -> None:
    done = run_cli("localize", "The pose is on top of water. The pose is north of gas station, pharmacy and clock.")
    assert done.returncode == 0, done.stderr
    assert "no place shows everything this description names; the most likely: " in done.stdout
    fits = run_cli("localize", README_QUERY)
    assert "the answer shows everything this description names" in fits.stdout


def _record(positions: int, offset_m: tuple[float, float], explains_all: bool, places: int = 1) -> dict[str, object]:
    found = {"places_fitting_equally": places, "positions_fitting_equally": positions, "spread_m": 0.0,
             "picked_by": "only place", "explains_all": explains_all, "confidence_10m": None,
             "places": [{"positions": positions}]}  # fmt: skip
    return {"answered_by": "search", "search": found, "offset_m": list(offset_m), "answer_tile": 7,
            "lat_deg": 0.0, "lon_deg": 0.0, "x_m": 0.0, "y_m": 0.0, "candidates": [],
            "read_as": "read as: on top of road"}  # fmt: skip


def test_one_grid_position_is_singular_and_a_full_fit_says_so() -> None:
    text = runtime_cmd._format_text(_record(1, (1.0, 2.0), True), tile_size_m=50.0)
    assert "answered by search (1 likely grid position within 10 m)" in text and "grid positions" not in text
    assert "the answer shows everything this description names (1 grid position)" in text
    partial = runtime_cmd._format_text(_record(3, (1.0, 2.0), False), tile_size_m=50.0)
    assert "no place shows everything this description names; the most likely: 1 place (3 grid positions)" in partial


def test_an_offset_beyond_half_a_tile_is_not_printed_as_inside_it() -> None:
    outside = runtime_cmd._format_text(_record(2, (30.0, 0.0), True), tile_size_m=50.0)
    assert "outside every tile, nearest tile 7, 30.000 m east" in outside and " in tile 7" not in outside
    toa = {k: v for k, v in _record(2, (0.0, -26.0), True).items() if k != "search"} | {"answered_by": "toa"}
    assert "answered by toa outside its tile 7: " in runtime_cmd._format_text(toa, tile_size_m=50.0)
    inside = runtime_cmd._format_text(_record(2, (25.0, -25.0), True), tile_size_m=50.0)
    assert " in tile 7, 25.000 m east" in inside


def _failing_localize(*_: object, **__: object) -> None:
    raise ZeroDivisionError("boom inside the runtime")


@pytest.mark.parametrize(("flag", "env", "shown"), [([], None, False), (["--debug"], None, True),
                                                    ([], "1", True), ([], "0", False)])  # fmt: skip
def test_debug_shows_the_traceback_the_one_line_error_hides(
    monkeypatch: pytest.MonkeyPatch, bundle_path: Path, flag: list[str], env: str | None, shown: bool
) -> None:
    from toloc_edge.runtime import Localizer

    monkeypatch.setattr(Localizer, "localize", _failing_localize)
    if env is None:
        monkeypatch.delenv("TOLOC_DEBUG", raising=False)
    else:
        monkeypatch.setenv("TOLOC_DEBUG", env)
    code, _, err = _main(*flag, "localize", QUERY, "--bundle", str(bundle_path))
    assert code == 1
    assert err.splitlines()[-1] == "error: localization failed: ZeroDivisionError: boom inside the runtime"
    assert ("Traceback (most recent call last)" in err) is shown and (len(err.splitlines()) == 1) is not shown
    assert ("_failing_localize" in err) is shown


def test_a_graph_onnxruntime_refuses_blames_the_bundle_but_memory_does_not(monkeypatch: pytest.MonkeyPatch) -> None:
    import onnxruntime as ort

    from toloc_edge.sessions import make_session

    with pytest.raises(BundleError, match="does not load in onnxruntime"):
        make_session(b"not a graph", 1, "text_graph")

    def out_of_memory(*_: object, **__: object) -> None:
        raise MemoryError("no room")

    monkeypatch.setattr(ort, "InferenceSession", out_of_memory)
    with pytest.raises(UserError) as refused:
        make_session(b"not a graph", 1, "text_graph")
    assert not isinstance(refused.value, BundleError) and refused.value.exit_code == 1
    assert "MemoryError" in str(refused.value) or "no room" in str(refused.value)
    assert isinstance(refused.value.__cause__, MemoryError)


@pytest.mark.parametrize(
    ("extra", "says"),
    [(["--pretrained", "clip.pt"], "--pretrained needs --from-queries"),
     (["--epochs-pr", "3"], "--epochs-pr needs --from-queries"),
     (["--from-queries", "--minutes", "1"], "--minutes is for generator training"),
     (["--from-queries", "--no-symmetries"], "--symmetries/--no-symmetries is for generator training")],
)  # fmt: skip
def test_train_refuses_the_other_modes_flags_in_one_line(tmp_path: Path, extra: list[str], says: str) -> None:
    code, _, err = _main("train", "--data", str(TINY_DATA), "--out", str(tmp_path / "run"), *extra)
    assert code == 2 and err.startswith(f"error: {says}") and len(err.splitlines()) == 1
    assert not (tmp_path / "run").exists()
