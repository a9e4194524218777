"""Write the shipped model package from a training checkpoint, and load its weights back into torch.

One command (`toloc-edge model package CKPT --out export/models/default`) writes every file of the package
(export.package_reader): the weights as safetensors (nothing that ships is unpickled), the config with
versions and the sha256 of each file, the tokenizer, the three ONNX graphs (each parity-checked against
torch at batch 1, 3 and 8) and a model card. The weights are rounded to float16 once, before anything is
exported (WEIGHT_DTYPE): the graphs then hold exactly the stored values, so a bundle made by `export` from the
package and one made by the torch-free `bundle build` agree, and each graph stores them as float16 at no cost in
accuracy (export.onnx_fp16): the shipped TINY package is 6.1 MB although every graph carries its own copy of its
weights (8.7 MB with float32 graphs, 11.9 MB with float32 weights).
"""

from __future__ import annotations

import hashlib
import json
import platform
from pathlib import Path
from typing import Any

import open_clip
import torch
from safetensors.torch import load_file, save_file

from export import package_reader as p
from export.checkpoint import build_model, load_model
from export.model import TOLocModel
from export.model.text_inference import pools_one_causal_row
from export.model_card import model_card
from export.onnx_export import OPSET, export_graphs, export_map_tower
from export.text_prefix import fixed_prefix_ids
from export.tokenizer import HintTokenizer, special_ids
from maps.taxonomy import TAXONOMY_VERSION
from maps.templates import TEMPLATES_VERSION
from toloc_edge import __version__
from toloc_edge.errors import InputFileError

WEIGHT_DTYPE = torch.float16
RUN_JSON = "run.json"


def last_metrics(payload: dict[str, Any]) -> dict[str, float]:
    """The numeric entries of a checkpoint's last history record (empty for an untrained model)."""
    history = payload.get("history") or [{}]
    return {k: float(v) for k, v in history[-1].items() if isinstance(v, (int, float)) and not isinstance(v, bool)}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def round_weights(model: TOLocModel, dtype: torch.dtype) -> None:
    """Round every floating parameter and buffer of the model to `dtype` in place (values stay float32)."""
    with torch.no_grad():
        for tensor in model.state_dict().values():
            if tensor.is_floating_point():
                rounded = tensor.to(dtype)
                if not torch.isfinite(rounded).all():
                    raise ValueError(f"a weight does not fit {dtype}")
                tensor.copy_(rounded.to(tensor.dtype))


def _state_tensors(model: TOLocModel, dtype: torch.dtype) -> dict[str, torch.Tensor]:
    """The state dict as standalone contiguous tensors (safetensors refuses shared or strided storage)."""
    out = {}
    for name, tensor in model.state_dict().items():
        tensor = tensor.detach().contiguous().clone()
        out[name] = tensor.to(dtype) if tensor.is_floating_point() else tensor
    return out


def training_run(checkpoint: Path) -> dict[str, Any]:
    """The recipe `toloc-edge train` left beside the checkpoint (run.json: cities, listing, options), if any."""
    path = checkpoint.parent / RUN_JSON
    try:
        run = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return {}
    return {k: run[k] for k in ("cities", "listing", "val_data", "options", "init_package_lineage") if k in run}


MAX_LINEAGE = 16


def init_package_lineage(package: Path) -> list[dict[str, Any]]:
    """The training runs a model package records (newest first): what a run started from it continues."""
    return list(p.read_model_package(package).config.get("training", {}).get("lineage", []))


def training_lineage(checkpoint: Path) -> list[dict[str, Any]]:
    """The runs behind a checkpoint, newest first: each run's recipe, then that of the checkpoint it was started
    from (its options.init_from), as far as run.json files are found beside them."""
    runs: list[dict[str, Any]] = []
    current: Path | None = checkpoint
    while current is not None and len(runs) < MAX_LINEAGE:
        run = training_run(current)
        if not run:
            break
        options = run.get("options", {})
        runs.append({"checkpoint": str(current), **{k: options.get(k) for k in ("minutes", "lr", "seed", "pr_share")}})
        init = options.get("init_from")
        current = Path(init) if init else None
        if current is not None and current.is_dir():  # started from a model package: its lineage at that time
            runs[-1]["init_from_package"] = str(current)
            recorded = run.get("init_package_lineage")
            runs.extend((init_package_lineage(current) if recorded is None else recorded)[: MAX_LINEAGE - len(runs)])
            break
    return runs


def write_model_package(checkpoint: Path, out: Path) -> dict[str, Any]:
    """Write every package file for a checkpoint into `out`; returns the config written plus file sizes."""
    torch.set_num_threads(1)
    model, tokenizer, payload = load_model(checkpoint)
    round_weights(model, WEIGHT_DTYPE)
    vocab, pad_id, eos_id = special_ids(tokenizer.json)
    prefix = fixed_prefix_ids(tokenizer) if pools_one_causal_row(model.text.tower) else None
    lineage = training_lineage(checkpoint)  # before writing: the run may have started from the package at `out`
    graphs, parity = export_graphs(model, vocab, pad_id, eos_id, prefix_ids=prefix)
    graphs[p.MAP_TOWER_GRAPH], parity[p.MAP_TOWER_GRAPH] = export_map_tower(model)
    out.mkdir(parents=True, exist_ok=True)
    save_file(_state_tensors(model, WEIGHT_DTYPE), str(out / p.WEIGHTS), metadata={"format": "pt"})
    (out / p.WEIGHTS).chmod(0o644)  # safetensors writes it owner-only; an installed package must be readable
    (out / p.TOKENIZER).write_text(tokenizer.json, encoding="utf-8")
    for name, graph in graphs.items():
        (out / name).write_bytes(graph)
    history = payload.get("history") or []
    config = {
        "format": p.PACKAGE_FORMAT,
        "version": p.PACKAGE_VERSION,
        "model_config": model.cfg.to_dict(),
        "tokenizer": {"fixed_prefix_ids": None if prefix is None else prefix.tolist(), "pad_id": pad_id},
        "trained": bool(history),
        "weights_dtype": str(WEIGHT_DTYPE).removeprefix("torch."),
        "metrics": last_metrics(payload),
        "training": {
            "epochs_done": int(payload.get("epoch_done", 0)),
            "train_seconds": float(payload.get("train_seconds", 0.0)),
            "checkpoint": checkpoint.name,
            "checkpoint_sha256": _sha256(checkpoint),
            "run": training_run(checkpoint),
            "lineage": lineage,
        },
        "parity_max_abs_diff": {name: {str(b): d for b, d in per.items()} for name, per in parity.items()},
        "versions": {
            "toloc_edge": __version__,
            "taxonomy": TAXONOMY_VERSION,
            "templates": TEMPLATES_VERSION,
            "onnx_opset": OPSET,
            "torch": torch.__version__,
            "open_clip": open_clip.__version__,
            "python": platform.python_version(),
        },
        "files": {name: _sha256(out / name) for name in p.CHECKED_FILES},
    }
    (out / p.CONFIG).write_text(json.dumps(config, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    (out / p.MODEL_CARD).write_text(model_card(config, history), encoding="utf-8")
    sizes = {f.name: f.stat().st_size for f in sorted(out.iterdir()) if f.is_file()}
    return {"out": str(out), "bytes": sizes, "total_bytes": sum(sizes.values()), **config}


def load_package_model(root: Path = p.DEFAULT_PACKAGE_DIR) -> tuple[TOLocModel, HintTokenizer, dict[str, Any]]:
    """The package's model (eval mode), its tokenizer and a checkpoint-like dict ({"history": [metrics]})."""
    package = p.read_model_package(root)
    if not (root / p.WEIGHTS).is_file():
        raise InputFileError(
            f"model package {root} has no {p.WEIGHTS} (a non-editable install leaves the weights out: only torch "
            "reads them): pass a checkpoint, or install from a clone with pip install -e '.[train]'"
        )
    model = build_model(package.model_config, package.tokenizer_json)
    try:
        state = {k: v.float() if v.is_floating_point() else v for k, v in load_file(str(root / p.WEIGHTS)).items()}
        model.load_state_dict(state)
    except (RuntimeError, OSError) as exc:
        raise InputFileError(f"model package {root}: weights do not fit its config: {exc}".splitlines()[0]) from None
    model.eval()
    paragraph = package.model_config.text_fusion == "paragraph"
    payload = {"history": [package.metrics] if package.metrics else [], "config": package.config}
    return model, HintTokenizer(package.tokenizer_json, paragraph=paragraph), payload


def load_any_model(source: Path | None) -> tuple[TOLocModel, HintTokenizer, dict[str, Any]]:
    """(model, tokenizer, checkpoint-like dict) from a checkpoint file, a model package folder, or (None) the
    shipped package."""
    if source is None:
        return load_package_model()
    if source.is_dir():
        return load_package_model(source)
    return load_model(source)
