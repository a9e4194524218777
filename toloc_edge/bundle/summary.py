"""What a bundle holds, as a JSON-ready summary and as lines of words, for `bundle info` and `export`."""

from __future__ import annotations

import os

from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import Bundle

# The codebooks are shared by all tiles but counted here: bytes per tile are all the tile storage over Z.
_TILE_ARRAYS = (s.D_O, s.PE_MEMORY, s.PE_MEMORY_SCALE, s.PE_MEMORY_CODEBOOK, s.TILE_CENTRES, s.TILE_IDS)


def summarize(bundle: Bundle) -> dict:
    """Sizes, dims, storage, geo-reference, versions and metrics of an open bundle."""
    manifest = bundle.manifest
    payloads = [bundle.payload(n) for n in bundle.names()]
    tile_bytes = sum(p.length for p in payloads if p.name in _TILE_ARRAYS)
    patches, channels = bundle.memory_dims()
    return {
        "path": str(bundle.path),
        "file_bytes": os.path.getsize(bundle.path),
        "format": manifest["format"],
        "schema_version": ".".join(str(v) for v in manifest["schema_version"]),
        "writer_version": manifest["writer_version"],
        "backbone": manifest["backbone"],
        "num_tiles": bundle.num_tiles,
        "descriptor_dim": bundle.payload(s.D_O).shape[1],
        "patches": patches,
        "channels": channels,
        "descriptor_dtype": bundle.payload(s.D_O).dtype,
        "feature_dtype": bundle.payload(s.PE_MEMORY).dtype
        + (" PQ codes" if s.PE_MEMORY_CODEBOOK in bundle.names() else ""),
        "bytes_per_tile": tile_bytes / bundle.num_tiles,
        # everything the device stores (graphs, tokenizer, grid, manifest and padding included) over Z
        "file_bytes_per_tile": os.path.getsize(bundle.path) / bundle.num_tiles,
        "tile_size_m": manifest["tile_size_m"],
        "px_per_m": manifest["px_per_m"],
        "geo": manifest["geo"],
        "taxonomy_version": manifest["taxonomy_version"],
        "template_version": manifest["template_version"],
        "tokenizer": manifest["tokenizer"],
        "classes": list(manifest["templates"]["classes"]),
        "listing": manifest["templates"].get("listing"),
        "metrics": manifest["metrics"],
        "model_config": manifest["model_config"],
        "payloads": [
            {"name": p.name, "kind": p.kind, "dtype": p.dtype, "shape": list(p.shape), "bytes": p.length}
            for p in payloads
        ],
    }


def describe(summary: dict) -> list[str]:
    """The summary in words, one fact a line."""
    geo, tok = summary["geo"], summary["tokenizer"]
    lines = [
        f"bundle {summary['path']} ({summary['file_bytes'] / 2**20:.2f} MiB), "
        f"{summary['format']} schema {summary['schema_version']}, "
        f"written by toloc-edge {summary['writer_version']}",
        f"model: {summary['backbone']}; "
        f"descriptors D={summary['descriptor_dim']} ({summary['descriptor_dtype']}), "
        f"PE memory {summary['patches']} x {summary['channels']} ({summary['feature_dtype']})",
        f"map: {summary['num_tiles']} tiles of {summary['tile_size_m']} m at {summary['px_per_m']} px/m, "
        f"{summary['bytes_per_tile']:.0f} bytes of tile arrays per tile, {summary['file_bytes_per_tile']:.0f} all-in; "
        f"origin {geo['origin_lat_deg']:.6f}, "
        f"{geo['origin_lon_deg']:.6f} ({geo['projection']})",
        f"text: context length {tok['context_length']}, pad id {tok['pad_id']}; "
        f"taxonomy v{summary['taxonomy_version']}, templates v{summary['template_version']}",
    ]
    metrics = summary["metrics"]
    lines.append(f"classes a description may use ({len(summary['classes'])}): " + ", ".join(summary["classes"]))
    lines.append("metrics at export: " + (", ".join(f"{k} {v}" for k, v in metrics.items()) or "none recorded"))
    lines.append("payloads:")
    for p in summary["payloads"]:
        what = f"{p['dtype']} {p['shape']}" if p["kind"] == s.KIND_ARRAY else "blob"
        lines.append(f"  {p['name']:<20} {what:<28} {p['bytes']:>12,} bytes")
    return lines
