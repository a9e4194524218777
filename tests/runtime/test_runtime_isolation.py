"""The runtime imports and localizes with torch, open_clip, shapely and the build side made unimportable."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tests.runtime.conftest import QUERY, REPO

BLOCKED = ("torch", "open_clip", "shapely", "osmium", "onnx", "maps", "export", "torchvision")

_SCRIPT = f"""
import importlib.abc, json, sys
BLOCKED = {BLOCKED!r}
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"blocked for this test: {{name}}")
        return None
sys.meta_path.insert(0, Block())
from toloc_edge.runtime import Localizer, answer_record
loc = Localizer.open(sys.argv[1])
record = answer_record(loc.localize(sys.argv[2], top_k_tiles=1), profile=False)
loaded = sorted(m for m in sys.modules if m.split(".")[0] in BLOCKED)
print(json.dumps({{"tile": record["tile"], "loaded": loaded}}))
"""


def test_runtime_localizes_without_torch_open_clip_shapely_or_build_side(bundle_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-c", _SCRIPT, str(bundle_path), QUERY],
        capture_output=True, text=True, cwd=REPO, check=False, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout)
    assert out["loaded"] == [] and isinstance(out["tile"], int)


def test_cli_localize_runs_without_the_build_side(bundle_path: Path) -> None:
    script = _SCRIPT.split("from toloc_edge.runtime")[0] + (
        "from toloc_edge.cli import main\n"
        "sys.argv = ['toloc-edge', 'localize', sys.argv[2], '--bundle', sys.argv[1]]\n"
        "main()\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script, str(bundle_path), QUERY],
        capture_output=True, text=True, cwd=REPO, check=False, timeout=120,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "lat, lon:" in done.stdout
