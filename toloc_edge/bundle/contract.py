"""Checks of a bundle manifest and its payload table, shared by the reader and the writer.

Every check raises BundleError with one line naming what is wrong, and runs on the manifest alone, before any
payload byte is touched or any buffer allocated.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass

import numpy as np

from toloc_edge.bundle import schema as s
from toloc_edge.errors import BundleError

_PLAIN_SCALARS = (str, int, float, bool, type(None))


@dataclass(frozen=True)
class PayloadSpec:
    """One payload as the manifest describes it: where it lies, what it is, and its checksum."""

    name: str
    kind: str
    dtype: str
    shape: tuple[int, ...]
    offset: int
    length: int
    sha256: str


def check_plain(obj: object, where: str = "manifest", depth: int = 0) -> None:
    """Refuse anything but str, int, float, bool, None, lists and str-keyed maps (no ext types, no bytes)."""
    if depth > s.MAX_MANIFEST_DEPTH:
        raise BundleError(f"bundle {where} nests deeper than {s.MAX_MANIFEST_DEPTH} levels")
    if isinstance(obj, dict):
        for key, value in obj.items():
            if not isinstance(key, str):
                raise BundleError(f"bundle {where} has a non-string key")
            check_plain(value, f"{where}.{key}", depth + 1)
    elif isinstance(obj, list):
        for item in obj:
            check_plain(item, where, depth + 1)
    elif not isinstance(obj, _PLAIN_SCALARS):
        raise BundleError(f"bundle {where} holds a value of unsupported type {type(obj).__name__}")


def check_manifest(manifest: object) -> dict:
    """Check format name, schema version and the required fields; warn when the minor version is newer."""
    if not isinstance(manifest, dict):
        raise BundleError("bundle manifest is not a map")
    check_plain(manifest)
    if manifest.get("format") != s.FORMAT_NAME:
        raise BundleError(f"not a {s.FORMAT_NAME} manifest (format is {manifest.get('format')!r})")
    version = manifest.get("schema_version")
    if not (isinstance(version, list) and len(version) == 2 and all(_is_int(v) and v >= 0 for v in version)):
        raise BundleError("bundle schema_version is not [major, minor]")
    major, minor = version
    if major != s.SCHEMA_MAJOR:
        raise BundleError(f"bundle schema version {major}.{minor} is not supported (this reader: {s.SCHEMA_MAJOR}.x)")
    if minor > s.SCHEMA_MINOR:
        warnings.warn(
            f"bundle schema {major}.{minor} is newer than this reader ({s.SCHEMA_MAJOR}.{s.SCHEMA_MINOR}): "
            "reading the fields it knows",
            stacklevel=3,
        )
    if not isinstance(manifest.get("writer_version"), str):
        raise BundleError("bundle manifest lacks writer_version")
    check_fields(manifest)
    return manifest


def check_fields(fields: dict) -> None:
    """Check the caller-supplied fields: present, of the right type, geo-reference and tokenizer sane."""
    for key, kind in s.REQUIRED_FIELDS.items():
        value = fields.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise BundleError(f"bundle manifest field {key!r} is missing or not a {_type_words(kind)}")
    for key in ("tile_size_m", "px_per_m"):
        if not (math.isfinite(fields[key]) and fields[key] > 0):
            raise BundleError(f"bundle manifest field {key!r} must be a positive number")
    geo = fields["geo"]
    lat, lon = geo.get("origin_lat_deg"), geo.get("origin_lon_deg")
    if not (_is_number(lat) and _is_number(lon) and abs(lat) <= 90.0 and abs(lon) <= 180.0):
        raise BundleError("bundle geo-reference has no valid origin_lat_deg / origin_lon_deg")
    if geo.get("projection") != s.PROJECTION:
        raise BundleError(f"bundle geo-reference projection {geo.get('projection')!r} is not {s.PROJECTION!r}")
    tok = fields["tokenizer"]
    length, pad = tok.get("context_length"), tok.get("pad_id")
    if not (_is_int(length) and 1 <= length <= s.MAX_CONTEXT_LENGTH and _is_int(pad) and pad >= 0):
        raise BundleError("bundle tokenizer needs an integer context_length (1..1024) and pad_id >= 0")


def payload_specs(manifest: dict, data_start: int, file_size: int) -> dict[str, PayloadSpec]:
    """Parse and bound the payload table: offsets aligned, inside the file, disjoint, sizes consistent."""
    table = manifest.get("payloads")
    if not isinstance(table, list) or len(table) > s.MAX_PAYLOADS:
        raise BundleError(f"bundle payload table is missing or has more than {s.MAX_PAYLOADS} entries")
    specs: dict[str, PayloadSpec] = {}
    for entry in table:
        spec = _parse_entry(entry)
        if spec.name in specs:
            raise BundleError(f"bundle payload {spec.name!r} appears twice")
        if spec.offset < data_start or spec.offset % s.ALIGN or spec.offset + spec.length > file_size:
            raise BundleError(
                f"bundle payload {spec.name!r} lies outside the file or off alignment "
                f"(offset {spec.offset}, length {spec.length}, file {file_size} bytes)"
            )
        specs[spec.name] = spec
    ordered = sorted(specs.values(), key=lambda p: p.offset)
    for before, after in itertools.pairwise(ordered):
        if before.offset + before.length > after.offset:
            raise BundleError(f"bundle payloads {before.name!r} and {after.name!r} overlap")
    check_contents(specs)
    return specs


def check_contents(specs: dict[str, PayloadSpec]) -> None:
    """Check the required payloads are present with the right kind, dtype, rank, and one tile count Z."""
    for name in s.REQUIRED_BLOBS:
        if name not in specs or specs[name].kind != s.KIND_BLOB:
            raise BundleError(f"bundle lacks the {name!r} blob")
    for name in s.REQUIRED_ARRAYS:
        if name not in specs or specs[name].kind != s.KIND_ARRAY:
            raise BundleError(f"bundle lacks the {name!r} array")
    if (specs[s.PE_MEMORY].dtype == "|i1") != (s.PE_MEMORY_SCALE in specs):
        raise BundleError(f"bundle must carry {s.PE_MEMORY_SCALE!r} exactly when the memory is int8")
    for name, dtypes in s.ARRAY_DTYPES.items():
        spec = specs.get(name)
        if spec is None:
            continue
        if spec.kind != s.KIND_ARRAY or spec.dtype not in dtypes or len(spec.shape) != s.ARRAY_NDIM[name]:
            raise BundleError(
                f"bundle array {name!r} is {spec.dtype} with {len(spec.shape)} dims; "
                f"expected one of {sorted(dtypes)} with {s.ARRAY_NDIM[name]} dims"
            )
    num_tiles = specs[s.D_O].shape[0]
    for name in (s.PE_MEMORY, s.PE_MEMORY_SCALE, s.TILE_CENTRES, s.TILE_IDS):
        if name in specs and specs[name].shape[0] != num_tiles:
            raise BundleError(f"bundle array {name!r} has {specs[name].shape[0]} tiles but d_O has {num_tiles}")
    if specs[s.TILE_CENTRES].shape[1] != 2:
        raise BundleError("bundle array 'tile_centres_xy' must be [Z, 2]")
    if num_tiles == 0 or min(specs[s.D_O].shape[1], *specs[s.PE_MEMORY].shape[1:]) == 0:
        raise BundleError("bundle holds no tiles or empty descriptors")


def _parse_entry(entry: object) -> PayloadSpec:
    if not isinstance(entry, dict) or set(entry) != s.PAYLOAD_KEYS:
        raise BundleError(f"bundle payload entry must have exactly the keys {sorted(s.PAYLOAD_KEYS)}")
    name, kind, dtype, shape = entry["name"], entry["kind"], entry["dtype"], entry["shape"]
    offset, length, digest = entry["offset"], entry["length"], entry["sha256"]
    if not (isinstance(name, str) and 0 < len(name) <= s.MAX_NAME_CHARS):
        raise BundleError("bundle payload has no valid name")
    if not (_is_int(offset) and _is_int(length) and offset >= 0 and 0 <= length <= s.MAX_PAYLOAD_BYTES):
        raise BundleError(f"bundle payload {name!r} has an invalid offset or length")
    if not (isinstance(digest, str) and len(digest) == 64 and all(c in "0123456789abcdef" for c in digest)):
        raise BundleError(f"bundle payload {name!r} has no valid sha256")
    if kind == s.KIND_BLOB:
        if dtype != "" or shape != []:
            raise BundleError(f"bundle blob {name!r} must have empty dtype and shape")
        return PayloadSpec(name, kind, "", (), offset, length, digest)
    if kind != s.KIND_ARRAY:
        raise BundleError(f"bundle payload {name!r} has unknown kind {kind!r}")
    if dtype not in s.DTYPE_WHITELIST:
        raise BundleError(f"bundle array {name!r} has dtype {dtype!r} outside the whitelist")
    if not (isinstance(shape, list) and 1 <= len(shape) <= s.MAX_NDIM):
        raise BundleError(f"bundle array {name!r} has an invalid shape")
    if not all(_is_int(d) and 0 <= d <= s.MAX_DIM for d in shape):
        raise BundleError(f"bundle array {name!r} has a dimension out of range")
    expected = math.prod(shape) * np.dtype(dtype).itemsize
    if expected != length:
        raise BundleError(f"bundle array {name!r}: shape {shape} of {dtype} needs {expected} bytes, not {length}")
    return PayloadSpec(name, kind, dtype, tuple(shape), offset, length, digest)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _type_words(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(k.__name__ for k in kinds)
