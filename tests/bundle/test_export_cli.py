"""`toloc-edge export` refuses bad arguments with exit 2 and one line, before loading any model."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    code = "from toloc_edge.cli import main; main()"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=60)


def test_unknown_quantize_mode_is_a_usage_error(tmp_path: Path) -> None:
    result = _cli("export", str(tmp_path / "x.pt"), "--data", str(tmp_path), "--out", "o.tolb", "--quantize", "int4")
    assert result.returncode == 2
    assert "Invalid value for '--quantize': 'int4' is not one of 'none', 'fp16', 'int8', 'pq', 'pq4'" in result.stderr


def test_missing_checkpoint_is_named(tmp_path: Path) -> None:
    result = _cli("export", str(tmp_path / "x.pt"), "--data", str(tmp_path), "--out", "o.tolb")
    assert result.returncode == 2 and "no checkpoint at" in result.stderr and "Traceback" not in result.stderr


def test_folder_without_meta_is_not_a_dataset(tmp_path: Path) -> None:
    (tmp_path / "x.pt").write_bytes(b"")
    result = _cli("export", str(tmp_path / "x.pt"), "--data", str(tmp_path), "--out", "o.tolb")
    assert result.returncode == 2 and "is not a dataset folder" in result.stderr
