"""Recipe of tests/data/runtime_tiny.tolb: a RANDOM-INIT (untrained) small TOLoc model, real export.

Build side ([train] extra). Needs the Helsinki dataset folder:
    toloc-edge maps build maps/data/helsinki.osm.pbf --out runs/data/helsinki
    .venv/bin/python tests/data/make_runtime_bundle.py runs/data/helsinki
Picks 48 val tiles spread over the val band, writes a reduced dataset folder for them
(tests/data/runtime_tiny/: meta.json, tiles.npz, queries_val.jsonl; the raster stays in the source folder),
a checkpoint of a seeded, untrained, narrow `tiny` model, and exports the bundle with fp16 F_O. Its answers
are meaningless; the runtime tests pin them only to catch silent changes in export, tokenizer or runtime.
"""

from __future__ import annotations

import io
import json
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import torch

from export.checkpoint import build_model, save_checkpoint
from export.configs import TINY
from export.export_bundle import build_bundle
from export.tokenizer import train_wordlevel
from maps.taxonomy import ALL_CLASSES

HERE = Path(__file__).resolve().parent
NUM_TILES = 48
QUERIES_PER_TILE = 2
SMALL = dict(text_width=32, text_layers=1, text_heads=2, hint_dim=32, vision_width=32, vision_layers=1,
             vision_heads=2, map_token_dim=16, embed_dim=32, toa_width=16, toa_heads=2)  # fmt: skip


def _npz(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, arr in arrays.items():
            with zf.open(f"{name}.npy", "w") as fh:
                np.lib.format.write_array(fh, arr)
    return buf.getvalue()


def _records(path: Path) -> list[dict]:
    with open(path, encoding="utf-8") as fh:
        return [json.loads(line) for line in fh if line.strip()]


def subset_dataset(source: Path, out: Path) -> tuple[np.ndarray, list[dict]]:
    """The reduced folder: chosen val tiles renumbered 0..N-1 (all 'val'), and their first queries."""
    meta = json.loads((source / "meta.json").read_text())
    with np.load(source / "tiles.npz") as tiles:
        centres, split = tiles["centre_xy"], tiles["split"]
    val = np.flatnonzero(split == meta["split_codes"].index("val"))
    chosen = val[np.linspace(0, len(val) - 1, NUM_TILES).round().astype(int)]
    new_id = {int(t): i for i, t in enumerate(chosen)}
    queries, per_tile = [], dict.fromkeys(new_id, 0)
    for rec in _records(source / "queries_val.jsonl"):
        tile = int(rec["tile_id"])
        if tile in new_id and per_tile[tile] < QUERIES_PER_TILE:
            per_tile[tile] += 1
            queries.append({**rec, "tile_id": new_id[tile], "query_id": len(queries)})
    out.mkdir(parents=True, exist_ok=True)
    (out / "meta.json").write_text(json.dumps(meta, indent=1, sort_keys=True))
    codes = np.full(NUM_TILES, meta["split_codes"].index("val"), dtype=np.uint8)
    (out / "tiles.npz").write_bytes(_npz({"centre_xy": centres[chosen], "split": codes}))
    with open(out / "queries_val.jsonl", "w", encoding="utf-8") as fh:
        fh.writelines(json.dumps(r, sort_keys=True) + "\n" for r in queries)
    return chosen, queries


def main(source: Path) -> None:
    """Write tests/data/runtime_tiny/ and tests/data/runtime_tiny.tolb."""
    folder = HERE / "runtime_tiny"
    _, queries = subset_dataset(source, folder)
    corpus = [s for r in _records(source / "queries_train.jsonl")[:5000] for s in r["hints"]]
    cfg = TINY.with_overrides(name="tiny-test-random", **SMALL)
    tokenizer_json = train_wordlevel(corpus, cfg.context_length, extra_words=ALL_CLASSES)
    torch.manual_seed(0)
    model = build_model(cfg, tokenizer_json)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / "data"
        shutil.copytree(folder, work)
        (work / "raster.npy.gz").symlink_to((source / "raster.npy.gz").resolve())
        ckpt = Path(tmp) / "random.pt"
        save_checkpoint(ckpt, model, tokenizer_json, {"epoch_done": 0, "history": []})
        report = build_bundle(ckpt, work, HERE / "runtime_tiny.tolb", quantize="fp16", split="val")
        shutil.copy(ckpt, HERE / "runtime_tiny_random.pt")
    print(json.dumps({"queries": len(queries), **report}, indent=1, default=str), file=sys.stderr)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
