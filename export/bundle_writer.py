"""Writer of .tolb bundles (numpy + msgpack only, no torch): refuses what the runtime would refuse."""

from __future__ import annotations

import hashlib
import os
import struct
from pathlib import Path

import msgpack
import numpy as np

from toloc_edge import __version__
from toloc_edge.bundle import schema as s
from toloc_edge.bundle.contract import PayloadSpec, check_contents, check_fields, check_manifest
from toloc_edge.bundle.reader import data_start, decode_manifest, open_bundle
from toloc_edge.errors import BundleError
from toloc_edge.verify import verify_bundle


def quantize_features(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-tile symmetric int8: q = round(x / scale), scale = max |x| / 127 (1 for an all-zero tile)."""
    peak = np.abs(features).reshape(features.shape[0], -1).max(axis=1).astype(np.float32)
    scale = np.where(peak > 0, peak / 127.0, 1.0).astype(np.float32)
    q = np.clip(np.rint(features / scale[:, None, None]), -127, 127).astype(np.int8)
    return q, scale


def _array_bytes(name: str, array: np.ndarray) -> tuple[str, bytes]:
    if not isinstance(array, np.ndarray) or array.dtype.str not in s.DTYPE_WHITELIST:
        kind = array.dtype.str if isinstance(array, np.ndarray) else type(array).__name__
        raise BundleError(f"array {name!r} has dtype {kind}, not one of {sorted(s.DTYPE_WHITELIST)}")
    if array.dtype.kind == "f" and not np.isfinite(array).all():
        raise BundleError(f"array {name!r} holds NaN or infinity")
    return array.dtype.str, np.ascontiguousarray(array).tobytes()


def _layout(
    arrays: dict[str, np.ndarray], blobs: dict[str, bytes]
) -> tuple[list[tuple[dict, bytes]], dict[str, PayloadSpec]]:
    """Payload entries (offsets relative to the data region) with their bytes, in a fixed order."""
    items: list[tuple[dict, bytes]] = []
    specs: dict[str, PayloadSpec] = {}
    cursor = 0
    both = sorted(set(arrays) & set(blobs))
    if both:
        raise BundleError(f"payloads {both} are given both as arrays and as blobs")
    entries = [(n, s.KIND_BLOB, "", [], bytes(b)) for n, b in blobs.items()]
    for name, array in arrays.items():
        dtype, raw = _array_bytes(name, array)
        entries.append((name, s.KIND_ARRAY, dtype, [int(d) for d in array.shape], raw))
    for name, kind, dtype, shape, raw in entries:
        digest = hashlib.sha256(raw).hexdigest()
        entry = {
            "name": name,
            "kind": kind,
            "dtype": dtype,
            "shape": shape,
            "offset": cursor,
            "length": len(raw),
            "sha256": digest,
        }
        specs[name] = PayloadSpec(name, kind, dtype, tuple(shape), cursor, len(raw), digest)
        items.append((entry, raw))
        cursor += -(-len(raw) // s.ALIGN) * s.ALIGN
    return items, specs


def _encode(manifest: dict) -> bytes:
    try:
        return msgpack.packb(manifest, use_bin_type=True, strict_types=False)
    except (TypeError, ValueError, OverflowError) as exc:
        raise BundleError(f"manifest field cannot be stored in a bundle: {exc}") from None


def _place(manifest: dict, items: list[tuple[dict, bytes]]) -> bytes:
    """Fix absolute offsets: the manifest length depends on them, so iterate until it stops changing."""
    base = 0
    while True:
        for entry, _ in items:
            entry["offset"] = entry["relative"] + base
        manifest["payloads"] = [{k: v for k, v in e.items() if k != "relative"} for e, _ in items]
        raw = _encode(manifest)
        start = data_start(len(raw))
        if start == base:
            return raw
        base = start


def write_bundle(
    path: str | os.PathLike[str],
    manifest_fields: dict,
    arrays: dict[str, np.ndarray],
    blobs: dict[str, bytes],
    load_check: bool = True,
) -> dict:
    """Write a bundle atomically, then load it as `bundle verify` does; returns the manifest written.

    load_check=False only reopens it with the reader (the fuzz harness writes ill-fitting graphs on purpose).
    """
    fields = dict(manifest_fields)
    reserved = sorted(set(fields) & set(s.WRITER_KEYS))
    if reserved:
        raise BundleError(f"manifest fields {reserved} are filled by the writer, not the caller")
    check_fields(fields)
    items, specs = _layout(arrays, blobs)
    check_contents(specs, fields)
    for entry, _ in items:
        entry["relative"] = entry["offset"]
    manifest = {
        "format": s.FORMAT_NAME,
        "schema_version": [s.SCHEMA_MAJOR, s.SCHEMA_MINOR],
        "writer_version": __version__,
        **fields,
    }
    raw_manifest = _place(manifest, items)
    check_manifest(decode_manifest(raw_manifest))
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    with open(tmp, "wb") as fh:
        digest = hashlib.sha256(raw_manifest).digest()
        fh.write(s.MAGIC + struct.pack("<Q", len(raw_manifest)) + digest + raw_manifest)
        for entry, raw in items:
            fh.write(b"\0" * (entry["offset"] - fh.tell()))
            fh.write(raw)
    try:
        if load_check:
            verify_bundle(tmp)
        else:
            with open_bundle(tmp) as written:
                written.verify_payloads()
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, path)
    return manifest
