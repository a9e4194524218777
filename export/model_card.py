"""MODEL_CARD.md of a model package, written from its config.json and the checkpoint's training history."""

from __future__ import annotations

from typing import Any

_SIZE_KEYS = ("text_width", "text_layers", "vision_width", "vision_layers", "f_o_grid", "embed_dim", "toa_width")


def _metrics_table(metrics: dict[str, float]) -> list[str]:
    if not metrics:
        return ["No validation metrics: this model was never trained."]
    rows = ["| metric | value |", "|---|---|"]
    rows += [f"| {name} | {value:.4g} |" for name, value in sorted(metrics.items())]
    return rows


def _recipe(training: dict[str, Any]) -> str:
    run = training.get("run") or {}
    if not run:
        return "no run.json was found beside the checkpoint; see README.md for the recipe"
    cities = ", ".join(run.get("cities", [])) or "unknown cities"
    listing = run.get("listing", "unknown")
    options = run.get("options", {})
    knobs = ", ".join(
        f"{k} {options[k]}" for k in ("samples", "batch_size", "lr", "minutes", "symmetries") if k in options
    )
    return f"cities {cities}, listing `{listing}`, validated on {run.get('val_data', 'unknown')}; {knobs}"


def lineage_sentence(training: dict[str, Any]) -> str:
    """One sentence naming the runs behind the checkpoint, newest first (empty for a single run)."""
    runs = training.get("lineage") or []
    if len(runs) < 2:
        return ""
    steps = [
        f"`{r['checkpoint']}` ({r['minutes']:g} min at peak lr {r['lr']:g}"
        + (
            f"; started from the package `{r['init_from_package']}`, its float16-rounded weights"
            if "init_from_package" in r
            else ""
        )
        + ")"
        for r in runs
    ]
    return (
        " Trained in "
        + f"{len(runs)} runs, each from the best checkpoint of the one before: "
        + ", from ".join(steps)
        + "."
    )


def model_card(config: dict[str, Any], history: list[dict[str, Any]]) -> str:
    """The card: what the model is, what it was trained on and how, its last metrics and its limits."""
    cfg = config["model_config"]
    training = config["training"]
    status = (
        f"Trained: {training['epochs_done']} epochs, {training['train_seconds'] / 60:.1f} min."
        if config["trained"]
        else "**PLACEHOLDER: an untrained, randomly initialized model.** Its answers are meaningless; it only lets "
        "`bundle build` and `export` run end to end until a trained checkpoint is packaged."
    )
    sizes = ", ".join(f"{key} {cfg[key]}" for key in _SIZE_KEYS)
    parity = ", ".join(f"{name} {max(per.values()):.1e}" for name, per in sorted(config["parity_max_abs_diff"].items()))
    versions = ", ".join(f"{k} {v}" for k, v in sorted(config["versions"].items()))
    lines = [
        f"# Model card: `{cfg['name']}` (toloc-edge default model)",
        "",
        status,
        "",
        "## What it is",
        f"TOLoc dual encoder ({cfg['text_fusion']} text fusion, {cfg['pooling']} pooling, {cfg['pe_head']} PE head, "
        f"{cfg['map_input']} map input): {sizes}.",
        "It maps five hint sentences (on top of, north, south, west, east) to a 50 m tile of an OpenStreetMap "
        "class raster and an offset inside it.",
        "",
        "## Data and protocol",
        "Trained on tiles and generated queries of `toloc-edge maps build` (taxonomy "
        f"v{config['versions']['taxonomy']}, templates v{config['versions']['templates']}): {_recipe(training)}. "
        f"Source checkpoint: `{training['checkpoint']}` (sha256 {training['checkpoint_sha256']})."
        + lineage_sentence(training),
        "",
        "## Metrics (last validation record of the checkpoint)",
        f"Measured on the checkpoint's float32 weights; the package stores them rounded to {config['weights_dtype']}.",
        *_metrics_table(config["metrics"]),
        f"History records: {len(history)}.",
        "",
        "## Files",
        "model.safetensors (weights), config.json (this config, versions, sha256 of every file), tokenizer.json, "
        "text.onnx, toa.onnx (the inference-form graphs a bundle carries), map_tower.onnx (tower input -> d_O and "
        "per-tile PE memory, for the torch-free `toloc-edge bundle build`).",
        f"Parity of each graph against torch at batch 1, 3 and 8 (max abs diff): {parity}.",
        f"Versions: {versions}.",
        "",
        "## Limits",
        "- Trained on a few cities; accuracy on other towns is the cross-city figure in docs/RESULTS.md, not the "
        "in-city one.",
        "- The text must follow the generator's templates and taxonomy; unknown words are ignored.",
        "- Positions are only as good as the OpenStreetMap data: unmapped places cannot be found.",
        "",
    ]
    return "\n".join(lines)
