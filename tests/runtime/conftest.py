"""Fixtures for runtime tests: the committed tiny bundle, a loaded Localizer, and a CLI runner."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from toloc_edge.runtime import Localizer

REPO = Path(__file__).resolve().parents[2]
TINY_BUNDLE = REPO / "tests" / "data" / "runtime_tiny.tolb"
QUERY = (
    "The pose is on top of road. The pose is north of building and tree. The pose is south of None. "
    "The pose is west of bench, street lamp and bollard. The pose is east of parking."
)


@pytest.fixture(scope="session")
def bundle_path() -> Path:
    return TINY_BUNDLE


@pytest.fixture(scope="session")
def localizer(bundle_path: Path) -> Localizer:
    return Localizer.open(bundle_path)


def run_cli(*args: str, stdin: str | None = None, stdin_bytes: bytes | None = None) -> subprocess.CompletedProcess[str]:
    """Run `toloc-edge ARGS` in a fresh interpreter, as a user would (`stdin_bytes`: raw bytes on stdin)."""
    cmd = [sys.executable, "-c", "from toloc_edge.cli import main; main()", *args]
    if stdin_bytes is None:
        return subprocess.run(cmd, input=stdin, capture_output=True, text=True, cwd=REPO, check=False, timeout=120)
    done = subprocess.run(cmd, input=stdin_bytes, capture_output=True, cwd=REPO, check=False, timeout=120)
    return subprocess.CompletedProcess(done.args, done.returncode, done.stdout.decode(), done.stderr.decode())
