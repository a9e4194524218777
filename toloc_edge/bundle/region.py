"""Region index files: several .tolb shards (one town or one area each) that answer as one region.

The index is a small JSON file beside its shards: for each shard its id, file (relative to the index), size,
whole-file sha256, manifest sha256 (the digest in the shard's prefix, so opening a shard checks that it is the
one indexed without hashing it), tile count and lat/lon bounds; and what every shard must share for their
scores to compare: the text graph, the TOA graph and the tokenizer (their payload sha256) and the template and
taxonomy versions. Each shard keeps its own local frame.

`read_index` checks the file's structure only (no shard is read); `verify_index` checks every shard in full
(`bundle verify INDEX`); `write_index` joins bundles built earlier into one index. Every refusal is one line
naming the shard at fault.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import Bundle, open_bundle
from toloc_edge.errors import BundleError

FORMAT_NAME = "toloc-edge region index"
VERSION = [1, 0]
MAX_INDEX_BYTES = 1 << 20
MAX_SHARDS = 4096
# The payloads whose bytes every shard must share, and the template fields likewise.
SHARED_PAYLOADS = (s.TEXT_GRAPH, s.TOA_GRAPH, s.TOKENIZER)
SHARED_TEMPLATE_KEYS = ("version", "taxonomy_version")
_SHARD_KEYS = {"id", "file", "bytes", "sha256", "manifest_sha256", "tiles", "bounds_deg"}
_BOUND_KEYS = ("lat_min_deg", "lat_max_deg", "lon_min_deg", "lon_max_deg")
_HASH_CHUNK_BYTES = 1 << 20


@dataclass(frozen=True)
class Shard:
    """One shard as its index describes it."""

    id: str
    file: str
    bytes: int
    sha256: str
    manifest_sha256: str
    tiles: int
    bounds_deg: dict[str, float]


@dataclass(frozen=True)
class RegionIndex:
    """A parsed region index: where it lies, what its shards share, and the shards."""

    path: Path
    shared: dict[str, Any]
    shards: tuple[Shard, ...]

    def shard_path(self, shard: Shard) -> Path:
        """The shard's file, beside the index."""
        return self.path.parent / shard.file


def is_index(path: str | os.PathLike[str]) -> bool:
    """Whether the file at `path` looks like a region index (JSON) rather than a bundle (its magic)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(len(s.MAGIC))
    except OSError:
        return False
    return head != s.MAGIC and head.lstrip()[:1] == b"{"


def _hex64(value: object) -> bool:
    return isinstance(value, str) and len(value) == 64 and all(c in "0123456789abcdef" for c in value)


def _shard_of(entry: object) -> Shard:
    if not isinstance(entry, dict) or set(entry) != _SHARD_KEYS:
        raise BundleError(f"region index shard entry must have exactly the keys {sorted(_SHARD_KEYS)}")
    name, file = entry["id"], entry["file"]
    if not (isinstance(name, str) and 0 < len(name) <= s.MAX_NAME_CHARS):
        raise BundleError("region index has a shard without a valid id")
    where = PurePosixPath(file) if isinstance(file, str) else None
    if where is None or where.is_absolute() or ".." in where.parts or not where.name:
        raise BundleError(f"region index shard {name!r} must name a file beside the index, not {file!r}")
    counts = (entry["bytes"], entry["tiles"])
    if not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in counts):
        raise BundleError(f"region index shard {name!r} has no valid bytes / tiles count")
    if not (_hex64(entry["sha256"]) and _hex64(entry["manifest_sha256"])):
        raise BundleError(f"region index shard {name!r} has no valid sha256")
    bounds = entry["bounds_deg"]
    if not (isinstance(bounds, dict) and set(bounds) == set(_BOUND_KEYS)):
        raise BundleError(f"region index shard {name!r} needs bounds_deg with {', '.join(_BOUND_KEYS)}")
    values = [bounds[k] for k in _BOUND_KEYS]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in values):
        raise BundleError(f"region index shard {name!r} has bounds that are not numbers")
    lat0, lat1, lon0, lon1 = values
    if not (-90.0 <= lat0 <= lat1 <= 90.0 and -180.0 <= lon0 <= lon1 <= 180.0):
        raise BundleError(f"region index shard {name!r} has bounds out of range or out of order")
    return Shard(name, file, entry["bytes"], entry["sha256"], entry["manifest_sha256"], entry["tiles"], bounds)


def read_index(path: str | os.PathLike[str]) -> RegionIndex:
    """Parse and check a region index without reading any shard; one-line BundleError on any fault."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise BundleError(f"cannot read region index {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_INDEX_BYTES:
        raise BundleError(f"region index {path} is over {MAX_INDEX_BYTES} bytes")
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise BundleError(f"region index {path} is not valid JSON") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME:
        raise BundleError(f"{path} is not a {FORMAT_NAME}")
    version = doc.get("version")
    if not (isinstance(version, list) and len(version) == 2 and version[0] == VERSION[0]):
        raise BundleError(f"region index version {version!r} is not supported (this reader: {VERSION[0]}.x)")
    shared = doc.get("shared")
    if not (isinstance(shared, dict) and all(_hex64(shared.get(name)) for name in SHARED_PAYLOADS)):
        raise BundleError(f"region index needs 'shared' with the sha256 of {', '.join(SHARED_PAYLOADS)}")
    entries = doc.get("shards")
    if not (isinstance(entries, list) and 0 < len(entries) <= MAX_SHARDS):
        raise BundleError(f"region index needs 1..{MAX_SHARDS} shards")
    shards = tuple(_shard_of(e) for e in entries)
    for key in ("id", "file"):
        if len({getattr(shard, key) for shard in shards}) != len(shards):
            raise BundleError(f"region index names a shard {key} twice")
    return RegionIndex(path, shared, shards)


def _shared_of(bundle: Bundle) -> dict[str, Any]:
    """What a bundle must share with every other shard of its region (from its manifest; no payload read)."""
    templates = bundle.manifest["templates"]
    shared: dict[str, Any] = {name: bundle.payload(name).sha256 for name in SHARED_PAYLOADS}
    shared.update({f"templates_{key}": templates.get(key) for key in SHARED_TEMPLATE_KEYS})
    return shared


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(_HASH_CHUNK_BYTES):
            digest.update(chunk)
    return digest.hexdigest()


def _manifest_sha256(path: Path) -> str:
    """The manifest digest stored in a bundle's prefix (what its reader checks the manifest against)."""
    with open(path, "rb") as fh:
        prefix = fh.read(s.PREFIX_BYTES)
    if len(prefix) < s.PREFIX_BYTES or prefix[: len(s.MAGIC)] != s.MAGIC:
        raise BundleError(f"{path} is not a .tolb bundle (bad magic)")
    return prefix[s.PREFIX_BYTES - s.DIGEST_BYTES :].hex()


def _bounds_deg(bundle: Bundle) -> dict[str, float]:
    """Lat/lon bounds of the bundle's tiles, windows included."""
    centres = np.asarray(bundle.array(s.TILE_CENTRES), dtype=np.float64)
    half = float(bundle.manifest["tile_size_m"]) / 2.0
    corners = np.concatenate([centres + np.array([dx, dy]) for dx in (-half, half) for dy in (-half, half)])
    latlon = bundle.frame.to_latlon(corners)
    lat, lon = latlon[:, 0], latlon[:, 1]
    values = (lat.min(), lat.max(), lon.min(), lon.max())
    return {key: round(float(v), 7) for key, v in zip(_BOUND_KEYS, values, strict=True)}


def open_shard(index: RegionIndex, shard: Shard) -> Bundle:
    """Open one shard, checking that it is the file indexed (size and manifest digest; its payloads are checked
    on first use as any bundle's); BundleError naming the shard otherwise."""
    path = index.shard_path(shard)
    if not path.is_file():
        raise BundleError(f"region shard {shard.id!r} ({shard.file}) is missing")
    if path.stat().st_size != shard.bytes or _manifest_sha256(path) != shard.manifest_sha256:
        raise BundleError(f"region shard {shard.id!r} ({shard.file}) is not the file indexed (size or manifest)")
    try:
        bundle = open_bundle(path)
    except BundleError as exc:
        raise BundleError(f"region shard {shard.id!r}: {exc}") from None
    if _shared_of(bundle) != index.shared:
        bundle.close()
        raise BundleError(f"region shard {shard.id!r} does not share the region's model and templates")
    return bundle


def verify_index(path: str | os.PathLike[str]) -> list[tuple[str, int]]:
    """Check a region index and every shard in full (whole-file sha256, then `bundle verify`'s checks);
    returns (shard id, payload count) per shard, BundleError naming the first shard at fault."""
    from toloc_edge.verify import verify_bundle

    index = read_index(path)
    checked = []
    for shard in index.shards:
        open_shard(index, shard).close()
        if _file_sha256(index.shard_path(shard)) != shard.sha256:
            raise BundleError(f"region shard {shard.id!r} ({shard.file}) fails its sha256 check (corrupt file)")
        try:
            checked.append((shard.id, verify_bundle(index.shard_path(shard))))
        except BundleError as exc:
            raise BundleError(f"region shard {shard.id!r}: {exc}") from None
    return checked


def write_index(bundles: list[Path], out: Path) -> dict[str, Any]:
    """Join bundles built earlier into a region index at `out` (each shard's id its file stem; the bundles must lie
    in out's folder and share one model); written to a temporary name, then renamed. Returns the index."""
    if not bundles:
        raise BundleError("a region index needs at least one bundle")
    entries, shared = [], None
    for path in bundles:
        path = Path(path)
        if path.resolve().parent != out.resolve().parent:
            raise BundleError(f"shard {path} must lie in the index's folder {out.resolve().parent}")
        with open_bundle(path) as bundle:
            bundle.verify_payloads()
            mine = _shared_of(bundle)
            if shared is None:
                shared = mine
            elif mine != shared:
                raise BundleError(f"shard {path.name} was built with another model or templates than {bundles[0]}")
            entries.append(
                {
                    "id": path.stem,
                    "file": path.name,
                    "bytes": path.stat().st_size,
                    "sha256": _file_sha256(path),
                    "manifest_sha256": _manifest_sha256(path),
                    "tiles": bundle.num_tiles,
                    "bounds_deg": _bounds_deg(bundle),
                }
            )
    doc = {"format": FORMAT_NAME, "version": VERSION, "shared": shared, "shards": entries}
    tmp = out.with_name(out.name + ".part")
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    try:
        read_index(tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    os.replace(tmp, out)
    return doc
