"""The rough edges a new user meets first: -h, shown defaults, bad checkpoints, empty data, progress when piped,
one compact JSON object, the class names of a bundle, and which place answered."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
import typer

from tests.runtime.conftest import QUERY, REPO, run_cli
from toloc_edge.cli import VERBS, build_app
from toloc_edge.commands.defaults import show_every_default
from tools.manifest_edits import cli_run

REAL = REPO / "tests" / "data" / "runtime_tiny"


def _commands() -> list[list[str]]:
    """Every command path of the CLI, groups included."""
    out: list[list[str]] = []

    def walk(command: object, path: list[str]) -> None:
        out.append(path)
        for name, sub in getattr(command, "commands", {}).items():
            walk(sub, [*path, name])

    walk(typer.main.get_command(build_app()), [])
    return out


def _in_process(*args: str) -> tuple[int, str]:
    """(exit code, stdout) of `toloc-edge ARGS` run through main() in this process (a traceback fails)."""
    outcome, stdout = cli_run(*args)
    assert outcome.startswith("exit "), outcome
    return int(outcome.removeprefix("exit ")), stdout


def test_dash_h_is_help_for_every_command() -> None:
    for path in _commands():
        code, stdout = _in_process(*path, "-h")
        assert code == 0 and "Usage:" in stdout, path


def test_a_verb_builds_only_itself_yet_help_lists_every_verb() -> None:
    script = (
        "import sys\nfrom toloc_edge.cli import main\nsys.argv = ['toloc-edge', 'localize', '-h']\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "print(sorted(m for m in sys.modules if m.endswith('_cmd')))"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=REPO, check=True)
    assert done.stdout.splitlines()[-1] == "['toloc_edge.commands.runtime_cmd']"
    _, root_help = _in_process("-h")
    assert all(verb in root_help for verb in VERBS)


def test_every_option_has_a_default_to_show(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "200")
    command = typer.main.get_command(build_app())
    show_every_default(command)
    missing = []
    for path in _commands():
        node = command
        for name in path:
            node = node.commands[name]  # type: ignore[attr-defined]
        for p in node.params:
            if p.param_type_name != "option" or p.required or p.name == "help":
                continue
            if not (isinstance(p.show_default, str) or (p.default is not None and p.show_default)):
                missing.append((" ".join(path), p.opts))
    assert missing == []
    _, help_text = _in_process("localize", "-h")
    help_text = " ".join(help_text.split())  # click wraps help at 80 columns whatever COLUMNS says (rich does not)
    assert "(the one shipped in the package)" in help_text and "(off)" in help_text


@pytest.mark.parametrize("kind", ["corrupt", "foreign"])
def test_a_bad_checkpoint_is_one_line_and_exit_2(monkeypatch: pytest.MonkeyPatch, tmp_path: Path, kind: str) -> None:
    torch = pytest.importorskip("torch")
    monkeypatch.setenv("TOLOC_PROGRESS_EVERY_S", "600")  # a slow torch import must not add a progress line
    checkpoint = tmp_path / "bad.pt"
    if kind == "corrupt":
        checkpoint.write_bytes(b"PK\x03\x04 not a torch file" * 20)
    else:
        torch.save({"state_dict": {"w": torch.zeros(2)}}, checkpoint)
    for args in (["export", str(checkpoint), "--data", str(REAL), "--out", str(tmp_path / "x.tolb")],
                 ["evaluate", str(checkpoint), "--data", str(REAL)]):  # fmt: skip
        done = run_cli(*args)
        assert done.returncode == 2, done.stderr
        assert done.stderr.count("\n") == 1 and "checkpoint" in done.stderr and "Traceback" not in done.stderr


def test_train_on_an_empty_folder_refuses_without_creating_its_out(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    done = run_cli("train", "--data", str(tmp_path / "empty"), "--out", str(tmp_path / "run"))
    assert done.returncode == 2 and "dataset folder" in done.stderr
    assert not (tmp_path / "run").exists()


def test_a_long_verb_prints_plain_progress_lines_when_piped(bundle_path: Path) -> None:
    cmd = [sys.executable, "-c", "from toloc_edge.cli import main; main()"]
    cmd += ["evaluate", "--bundle", str(bundle_path), "--data", str(REAL), "--json"]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("evaluate: ")]
    assert lines and lines[-1].startswith("evaluate: done in")  # the beats between depend on the machine's speed
    assert all(line.startswith("evaluate: running, ") for line in lines[:-1])


def test_a_heartbeat_beats_while_the_verb_runs() -> None:
    import io

    from toloc_edge.commands.heartbeat import Heartbeat

    stream = io.StringIO()
    with Heartbeat("build", stream=stream, every_s=0.001):
        while "build: running" not in stream.getvalue():  # waits for the beat, whatever the machine's speed
            time.sleep(0.001)
    lines = stream.getvalue().splitlines()
    assert lines[0].startswith("build: running, ") and lines[-1].startswith("build: done")


def test_json_is_one_compact_object_with_per_query_detail_only_when_asked(bundle_path: Path) -> None:
    args = ["evaluate", "--bundle", str(bundle_path), "--data", str(REAL), "--json"]
    plain, detailed = run_cli(*args), run_cli(*args, "--per-query")
    assert plain.stdout.count("\n") == 1 and detailed.stdout.count("\n") == 1
    assert "errors_m" not in json.loads(plain.stdout)
    assert len(json.loads(detailed.stdout)["errors_m"]) == json.loads(plain.stdout)["queries"]
    info = run_cli("bundle", "info", str(bundle_path), "--json")
    assert info.stdout.count("\n") == 1


def test_bundle_info_names_the_classes_a_description_may_use(bundle_path: Path) -> None:
    summary = json.loads(run_cli("bundle", "info", str(bundle_path), "--json").stdout)
    assert "building" in summary["classes"] and "street lamp" in summary["classes"]
    text = run_cli("bundle", "info", str(bundle_path)).stdout
    assert f"classes a description may use ({len(summary['classes'])}): building" in text


def test_the_text_answer_names_what_answered_first(bundle_path: Path) -> None:
    done = run_cli("localize", QUERY, "--bundle", str(bundle_path))
    record = json.loads(run_cli("localize", QUERY, "--bundle", str(bundle_path), "--json").stdout)
    read_as, first = done.stdout.splitlines()[:2]
    assert read_as == record["read_as"] and read_as.startswith("read as: ")
    assert first.startswith(f"answered by {record['answered_by']}")
    assert f"in tile {record['answer_tile']}" in first


def test_an_unknown_observer_is_refused_in_one_line(bundle_path: Path) -> None:
    done = run_cli("evaluate", "--bundle", str(bundle_path), "--data", str(REAL), "--observer", "chatty")
    assert done.returncode == 2 and "unknown observer 'chatty'" in done.stderr and "Traceback" not in done.stderr


def test_an_observer_needs_the_datasets_raster_and_says_so(bundle_path: Path) -> None:
    done = run_cli("evaluate", "--bundle", str(bundle_path), "--data", str(REAL), "--observer", "casual")
    assert done.returncode == 2 and "has no raster.npy.gz" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
