"""The map side builds datasets without torch; it is torch-free by design (DESIGN.md, layout)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from tests.maps.conftest import CROP

BLOCK_TORCH = """
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'torch', 'open_clip', 'onnx', 'onnxruntime'}:
            raise ImportError('blocked in this test: ' + name)
        return None
sys.meta_path.insert(0, _Block())
from pathlib import Path
from maps.build import BuildOptions, build_dataset
from maps.oracle import run_oracle
from maps.dataset import load_dataset
build_dataset(Path(sys.argv[1]), Path(sys.argv[2]), BuildOptions(stride_m=25.0))
print(len(load_dataset(sys.argv[2]).queries('train')))
"""


def test_maps_builds_a_dataset_with_torch_and_onnx_unimportable(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-c", BLOCK_TORCH, str(CROP), str(tmp_path / "ds")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert int(result.stdout.strip()) > 0
