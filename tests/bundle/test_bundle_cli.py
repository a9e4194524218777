"""`toloc-edge bundle info|verify`: words or JSON on stdout, exit 0, or exit 3 with one line on stderr."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from export.bundle_writer import write_bundle
from tools.bundle_fixture import fixture_payloads


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    code = "from toloc_edge.cli import main; main()"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=60)


def test_info_says_what_the_bundle_holds(bundle_path: Path) -> None:
    result = _cli("bundle", "info", str(bundle_path))
    assert result.returncode == 0, result.stderr
    assert "6 tiles of 50 m at 4 px/m" in result.stdout
    assert "PE memory 4 x 4 (|i1)" in result.stdout


def test_info_json_is_clean_json_with_bytes_per_tile(bundle_path: Path) -> None:
    result = _cli("bundle", "info", str(bundle_path), "--json")
    summary = json.loads(result.stdout)
    assert summary["num_tiles"] == 6
    assert summary["bytes_per_tile"] == (6 * 8 * 4 + 6 * 16 + 6 * 4 * 4 + 6 * 4) / 6
    assert summary["file_bytes_per_tile"] == bundle_path.stat().st_size / 6


def test_verify_passes_a_good_bundle(bundle_path: Path) -> None:
    result = _cli("bundle", "verify", str(bundle_path))
    assert result.returncode == 0 and result.stdout.startswith("ok:")


def test_verify_refuses_swapped_graphs_with_exit_3_and_one_line(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads()
    blobs["text.onnx"], blobs["toa.onnx"] = blobs["toa.onnx"], blobs["text.onnx"]
    write_bundle(tmp_path / "swapped.tolb", fields, arrays, blobs, load_check=False)
    result = _cli("bundle", "verify", str(tmp_path / "swapped.tolb"))
    assert result.returncode == 3
    assert result.stderr.count("\n") == 1 and result.stderr.startswith("error: bundle graph 'text.onnx'")


def test_info_on_a_corrupt_file_exits_3_without_traceback(tmp_path: Path, bundle_path: Path) -> None:
    data = bytearray(bundle_path.read_bytes())
    data[-3] ^= 0x10
    (tmp_path / "bad.tolb").write_bytes(bytes(data))
    result = _cli("bundle", "info", str(tmp_path / "bad.tolb"))
    assert result.returncode == 3 and "Traceback" not in result.stderr
    assert "sha256" in result.stderr
