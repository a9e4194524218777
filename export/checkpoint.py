"""Checkpoints: state dicts + config dict + tokenizer JSON in one torch.save file, read back with weights_only=True."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from export.configs import ModelConfig
from export.model import TOLocModel
from export.tokenizer import HintTokenizer, special_ids
from toloc_edge.errors import InputFileError

CHECKPOINT_FORMAT = "toloc-checkpoint"
CHECKPOINT_VERSION = 1


def build_model(cfg: ModelConfig, tokenizer_json: str) -> TOLocModel:
    """A fresh model whose vocabulary and special ids come from the tokenizer."""
    vocab_size, pad_id, eos_id = special_ids(tokenizer_json)
    return TOLocModel(cfg, cfg.vocab_size or vocab_size, pad_id, eos_id)


def save_checkpoint(path: Path, model: TOLocModel, tokenizer_json: str, state: dict[str, Any]) -> None:
    """Write atomically (tmp + rename) so an interrupted run leaves the previous checkpoint intact."""
    payload = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "config": model.cfg.to_dict(),
        "tokenizer_json": tokenizer_json,
        "model": model.state_dict(),
        **state,
    }
    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def read_checkpoint(path: Path) -> dict[str, Any]:
    """The raw checkpoint dict (tensors and plain Python values only); InputFileError (exit 2, one line) for a
    file that is corrupt, not a torch file, or another program's checkpoint."""
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except OSError as exc:
        raise InputFileError(f"cannot read checkpoint {path}: {exc.strerror or exc}") from None
    except Exception as exc:
        raise InputFileError(f"{path} is not a readable torch checkpoint ({_one_line(exc)})") from exc
    if not isinstance(payload, dict) or payload.get("format") != CHECKPOINT_FORMAT:
        raise InputFileError(f"{path} is not a toloc-edge checkpoint (written by `toloc-edge train`)")
    if payload.get("version") != CHECKPOINT_VERSION:
        raise InputFileError(
            f"{path} is a toloc-edge checkpoint v{payload.get('version')}; this reads v{CHECKPOINT_VERSION}"
        )
    return payload


def _one_line(exc: Exception, limit: int = 400) -> str:
    """The exception's type and message on one line (load_state_dict names each missing or mismatched weight on
    its own line), cut to `limit` characters."""
    text = " ".join(str(exc).split())
    text = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def load_model(path: Path) -> tuple[TOLocModel, HintTokenizer, dict[str, Any]]:
    """Model (eval mode), its tokenizer and the checkpoint dict."""
    payload = read_checkpoint(path)
    try:
        cfg = ModelConfig.from_dict(payload["config"])
        model = build_model(cfg, payload["tokenizer_json"])
        model.load_state_dict(payload["model"])
        tokenizer = HintTokenizer(payload["tokenizer_json"], paragraph=cfg.text_fusion == "paragraph")
    except Exception as exc:
        raise InputFileError(f"checkpoint {path} does not hold a model this version builds ({_one_line(exc)})") from exc
    model.eval()
    return model, tokenizer, payload


def model_from_checkpoint(path: Path, overrides: dict[str, Any] | None = None) -> tuple[TOLocModel, str]:
    """A model for further training: the checkpoint's (or model package folder's) config with overrides, its
    tokenizer, and every weight whose shape still fits (the rest keep their fresh initialization)."""
    if path.is_dir():  # a model package: its float16-rounded weights, as shipped
        from export.model_package import load_package_model

        packaged, tokenizer, _ = load_package_model(path)
        source = {"config": packaged.cfg.to_dict(), "tokenizer_json": tokenizer.json, "model": packaged.state_dict()}
    else:
        source = read_checkpoint(path)
    cfg = ModelConfig.from_dict(source["config"]).with_overrides(**(overrides or {}))
    tokenizer_json = source["tokenizer_json"]
    model = build_model(cfg, tokenizer_json)
    own = model.state_dict()
    model.load_state_dict(
        {k: v for k, v in source["model"].items() if k in own and own[k].shape == v.shape}, strict=False
    )
    return model, tokenizer_json
