"""The shipped model package, read without torch: config, tokenizer and the three inference graphs.

A package is a folder (export/models/default/) written by export.model_package: config.json (ModelConfig,
versions, parity, the sha256 of every other file), model.safetensors (the weights, for torch), tokenizer.json,
text.onnx, toa.onnx, map_tower.onnx and MODEL_CARD.md. `bundle build` reads it here; `toloc-edge export` without
a checkpoint loads its weights through export.model_package. The wheel ships the default package without its
weights (OPTIONAL_FILES): only torch reads them, and a clone or an editable install has them.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from export.configs import ModelConfig
from toloc_edge.errors import InputFileError

PACKAGE_FORMAT = "toloc-model-package"
PACKAGE_VERSION = 1
DEFAULT_PACKAGE_DIR = Path(__file__).resolve().parent / "models" / "default"
CONFIG = "config.json"
WEIGHTS = "model.safetensors"
TOKENIZER = "tokenizer.json"
TEXT_GRAPH = "text.onnx"
TOA_GRAPH = "toa.onnx"
MAP_TOWER_GRAPH = "map_tower.onnx"
MODEL_CARD = "MODEL_CARD.md"
CHECKED_FILES = (WEIGHTS, TOKENIZER, TEXT_GRAPH, TOA_GRAPH, MAP_TOWER_GRAPH)
# May be absent (a runtime wheel leaves them out, 2.8 MiB); checked like the rest whenever present.
OPTIONAL_FILES = (WEIGHTS,)


@dataclass(frozen=True)
class ModelPackage:
    """A read and checksum-checked model package."""

    root: Path
    config: dict[str, Any]
    model_config: ModelConfig
    tokenizer_json: str

    def graph(self, name: str) -> bytes:
        """One of the package's ONNX graphs (TEXT_GRAPH, TOA_GRAPH, MAP_TOWER_GRAPH), as checked at read."""
        return (self.root / name).read_bytes()

    @property
    def fixed_prefix_ids(self) -> np.ndarray | None:
        """int64 [5, P] template prefix the text graph skips, or None when it runs whole hints."""
        prefix = self.config["tokenizer"]["fixed_prefix_ids"]
        return None if prefix is None else np.asarray(prefix, dtype=np.int64)

    @property
    def metrics(self) -> dict[str, float]:
        """The checkpoint's last validation metrics (empty for an untrained model)."""
        return dict(self.config.get("metrics", {}))


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def read_model_package(root: Path = DEFAULT_PACKAGE_DIR) -> ModelPackage:
    """Open a package folder; one-line InputFileError if a file is missing, altered or of another version."""
    config_path = root / CONFIG
    if not config_path.is_file():
        raise InputFileError(f"no model package at {root} (no {CONFIG}); write one with `toloc-edge model package`")
    try:
        config = json.loads(config_path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputFileError(f"corrupt {config_path}: {exc}") from None
    if config.get("format") != PACKAGE_FORMAT or config.get("version") != PACKAGE_VERSION:
        raise InputFileError(f"{root} is not a {PACKAGE_FORMAT} v{PACKAGE_VERSION}")
    for name in CHECKED_FILES:
        path = root / name
        if not path.is_file():
            if name in OPTIONAL_FILES:
                continue
            raise InputFileError(f"model package {root} lacks {name}")
        if _sha256(path) != config["files"].get(name):
            raise InputFileError(f"model package {root}: {name} does not match the sha256 in {CONFIG}")
    try:
        model_config = ModelConfig.from_dict(config["model_config"])
    except (TypeError, ValueError) as exc:
        raise InputFileError(f"model package {root}: bad model_config: {exc}") from None
    tokenizer_json = (root / TOKENIZER).read_text(encoding="utf-8")
    return ModelPackage(root, config, model_config, tokenizer_json)
