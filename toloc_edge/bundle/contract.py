"""The bundle contract on the manifest: every key, type and numeric range, and the payload table against the
payload registry (schema.PAYLOADS). The reader runs it on every open, so the writer (which reopens what it
wrote), `bundle verify` and the runtime's loader all check the same rules.

Every check raises BundleError with one line naming what is wrong, and runs on the manifest alone, before any
payload byte is touched or any buffer allocated. What needs a payload decoded (tokenizer, graphs, description
grid) is checked by the runtime's own loaders, which toloc_edge.verify runs for the writer and `bundle verify`.
"""

from __future__ import annotations

import itertools
import math
import string
import warnings
from dataclasses import dataclass
from typing import TypeGuard

import numpy as np

from toloc_edge.bundle import schema as s
from toloc_edge.errors import BundleError
from toloc_edge.grid_payload import grid_spec_problem
from toloc_edge.observer import styles_from_manifest

_PLAIN_SCALARS = (str, int, float, bool, type(None))
# bounds of templates.lexicon: phrases per class and characters per phrase
MAX_LEXICON_PHRASES = 256
MAX_LEXICON_PHRASE_CHARS = 64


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
    """Check the caller-supplied fields: present, of the right type, in range (templates, tokenizer, geo, grid)."""
    for key, kind in s.REQUIRED_FIELDS.items():
        value = fields.get(key)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise BundleError(f"bundle manifest field {key!r} is missing or not a {_type_words(kind)}")
    _check_range(fields["tile_size_m"], "tile_size_m", 0.0, s.MAX_TILE_SIZE_M)
    _check_range(fields["px_per_m"], "px_per_m", 0.0, s.MAX_PX_PER_M)
    if not isinstance(fields.get("export", {}), dict):
        raise BundleError("bundle manifest field 'export' is not a map")
    _check_geo(fields["geo"])
    _check_tokenizer(fields["tokenizer"])
    _check_templates(fields["templates"])
    if "description_grid" in fields:
        problem = grid_spec_problem(fields["description_grid"])
        if problem is not None:
            raise BundleError(f"bundle {problem}")
    if "confidence" in fields:
        _check_confidence(fields["confidence"])
    if "observer" in fields:
        _check_observer(fields["observer"])


def _check_range(value: object, where: str, low: float, high: float) -> None:
    """A finite number with low < value <= high."""
    if not (_is_number(value) and low < value <= high):
        raise BundleError(f"bundle manifest field {where!r} must be a number in ({low:g}, {high:g}]")


def _check_geo(geo: dict) -> None:
    lat, lon = geo.get("origin_lat_deg"), geo.get("origin_lon_deg")
    if not (_is_number(lat) and _is_number(lon) and abs(lat) < 90.0 and abs(lon) <= 180.0):
        raise BundleError("bundle geo-reference has no valid origin_lat_deg / origin_lon_deg")
    if geo.get("projection") != s.PROJECTION:
        raise BundleError(f"bundle geo-reference projection {geo.get('projection')!r} is not {s.PROJECTION!r}")


def _check_tokenizer(tok: dict) -> None:
    length, pad = tok.get("context_length"), tok.get("pad_id")
    if not (_is_int(length) and 1 <= length <= s.MAX_CONTEXT_LENGTH):
        raise BundleError(f"bundle tokenizer needs an integer context_length in 1..{s.MAX_CONTEXT_LENGTH}")
    if not (_is_int(pad) and 0 <= pad <= s.MAX_TOKEN_ID):
        raise BundleError("bundle tokenizer needs an integer pad_id >= 0")
    if not isinstance(tok.get("lowercase", False), bool):
        raise BundleError("bundle tokenizer field 'lowercase' is not true or false")
    prefix = tok.get("fixed_prefix_ids")
    if prefix is None:
        return
    rows = prefix if isinstance(prefix, list) and len(prefix) == s.NUM_DIRECTIONS else []
    widths = {len(row) if isinstance(row, list) else -1 for row in rows}
    ids = [i for row in rows if isinstance(row, list) for i in row]
    in_range = all(_is_int(i) and 0 <= i <= s.MAX_TOKEN_ID for i in ids)
    if not (len(widths) == 1 and 0 < min(widths) < length and in_range):
        raise BundleError(
            f"bundle tokenizer fixed_prefix_ids must be {s.NUM_DIRECTIONS} rows of P token ids, 0 < P < context_length"
        )


def _check_templates(templates: dict) -> None:
    """The hint wording the runtime reads and writes: five directions, two templates, the class names, the cap."""
    directions = templates.get("directions")
    if not (_strings(directions) and len(directions) == s.NUM_DIRECTIONS):
        raise BundleError(f"bundle templates.directions must be {s.NUM_DIRECTIONS} distinct non-empty names")
    _check_template(templates.get("top_template"), "top_template", ("semantic",))
    _check_template(templates.get("direction_template"), "direction_template", ("direction", "semantic"))
    for key in ("none_word", "list_separator", "list_last_separator"):
        value = templates.get(key)
        if not (isinstance(value, str) and (value.strip() or key != "none_word")):
            raise BundleError(f"bundle templates.{key} is missing or not a string")
    classes = templates.get("classes")
    if not _strings(classes) or len(classes) > s.MAX_CLASSES:
        raise BundleError(f"bundle templates.classes must be 1..{s.MAX_CLASSES} distinct non-empty class names")
    cap = templates.get("max_classes_per_hint")
    if cap is not None and not (_is_int(cap) and 1 <= cap <= len(classes)):
        raise BundleError("bundle templates.max_classes_per_hint must be null or 1..the number of classes")
    if not isinstance(templates.get("listing", ""), str):
        raise BundleError("bundle templates.listing is not a string")
    if "lexicon" in templates:
        _check_lexicon(templates["lexicon"], classes)


def _check_lexicon(lexicon: object, classes: list) -> None:
    """The optional lexicon (class -> phrases naming it): known classes, short non-empty phrases, each phrase
    naming one class. Without it the runtime reads class names only."""
    table = lexicon.get("classes") if isinstance(lexicon, dict) else None
    if not (isinstance(lexicon, dict) and _is_int(lexicon.get("version")) and isinstance(table, dict)):
        raise BundleError("bundle templates.lexicon must be a map with an integer version and a classes map")
    seen: set[str] = set()
    for name, phrases in table.items():
        if name not in classes or not isinstance(phrases, list) or len(phrases) > MAX_LEXICON_PHRASES:
            raise BundleError(f"bundle templates.lexicon names {name!r}: not a class, or not a list of phrases")
        for phrase in phrases:
            if not (isinstance(phrase, str) and phrase.strip() and len(phrase) <= MAX_LEXICON_PHRASE_CHARS):
                raise BundleError(f"bundle templates.lexicon phrase for {name!r} is empty, too long or not text")
            if phrase.casefold() in seen:
                raise BundleError(f"bundle templates.lexicon phrase {phrase!r} names more than one class")
            seen.add(phrase.casefold())


def _check_template(template: object, key: str, fields: tuple[str, ...]) -> None:
    """A str.format template naming exactly `fields`, in that order, each once."""
    named: list[str] = []
    if isinstance(template, str):
        try:
            named = [f for _, f, _, _ in string.Formatter().parse(template) if f is not None]
        except ValueError:
            named = []
    if named != list(fields):
        slots = " then ".join("{" + f + "}" for f in fields)
        raise BundleError(f"bundle templates.{key} must be a sentence with {slots}, each once")


def _check_observer(entry: object) -> None:
    """The observer styles the search assumes (toloc_edge.observer): parsed as the search parses them."""
    try:
        styles_from_manifest(entry)
    except (TypeError, ValueError) as exc:
        raise BundleError(f"bundle observer entry is not usable: {exc}") from None


def _check_confidence(entry: object) -> None:
    """The calibrated-confidence fit: one finite weight per feature of runtime.confidence_features."""
    temperature = entry.get("prior_temperature", 1.0) if isinstance(entry, dict) else None
    if not (_is_number(temperature) and 0.0 < temperature <= 1e6):
        raise BundleError("bundle confidence 'prior_temperature' must be a number in (0, 1e6]")
    features = entry.get("features") if isinstance(entry, dict) else None
    if features not in [list(names) for names in (*s.USABLE_CONFIDENCE_FEATURES, s.LEGACY_CONFIDENCE_FEATURES)]:
        raise BundleError(f"bundle confidence must be fitted on the features {', '.join(s.CONFIDENCE_FEATURES)}")
    weights = entry.get("weights") if isinstance(entry, dict) else None
    count = len(features)
    if not (isinstance(weights, list) and len(weights) == count and all(map(_is_number, weights))):
        raise BundleError(f"bundle confidence needs 'weights': {count} finite numbers")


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
    check_contents(specs, manifest)
    return specs


def check_contents(specs: dict[str, PayloadSpec], fields: dict) -> None:
    """Check the payloads against the registry: required ones present, kind, dtype, rank, one tile count Z, and
    each companion manifest entry present exactly when its payload is."""
    for name, rule in s.PAYLOADS.items():
        spec = specs.get(name)
        if spec is None:
            if rule.required:
                raise BundleError(f"bundle lacks the {name!r} {rule.kind}")
            if rule.manifest_key is not None and rule.manifest_key in fields:
                raise BundleError(f"bundle manifest has {rule.manifest_key!r} but no {name!r} payload")
            continue
        if spec.kind != rule.kind:
            raise BundleError(f"bundle payload {name!r} must be a {rule.kind}")
        if rule.kind == s.KIND_ARRAY and (spec.dtype not in rule.dtypes or len(spec.shape) != rule.ndim):
            raise BundleError(
                f"bundle array {name!r} is {spec.dtype} with {len(spec.shape)} dims; "
                f"expected one of {sorted(rule.dtypes)} with {rule.ndim} dims"
            )
        if rule.manifest_key is not None and rule.manifest_key not in fields:
            raise BundleError(f"bundle payload {name!r} needs the manifest entry {rule.manifest_key!r}")
    if (specs[s.PE_MEMORY].dtype == "|i1") != (s.PE_MEMORY_SCALE in specs):
        raise BundleError(f"bundle must carry {s.PE_MEMORY_SCALE!r} exactly when the memory is int8")
    if (specs[s.PE_MEMORY].dtype == "|u1") != (s.PE_MEMORY_CODEBOOK in specs):
        raise BundleError(f"bundle must carry {s.PE_MEMORY_CODEBOOK!r} exactly when the memory is uint8 codes")
    if s.PE_MEMORY_CODEBOOK in specs:
        subspaces, centroids, _ = specs[s.PE_MEMORY_CODEBOOK].shape
        if subspaces != specs[s.PE_MEMORY].shape[2] or centroids != 256:
            raise BundleError(f"bundle array {s.PE_MEMORY_CODEBOOK!r} must be [S, 256, C / S] for codes [Z, M, S]")
    num_tiles = specs[s.D_O].shape[0]
    for name, rule in s.PAYLOADS.items():
        if rule.per_tile and name in specs and specs[name].shape[0] != num_tiles:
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


def _is_int(value: object) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: object) -> TypeGuard[float]:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _strings(value: object) -> TypeGuard[list[str]]:
    """A non-empty list of distinct strings, each with a visible character."""
    return (
        isinstance(value, list)
        and len(value) > 0
        and all(isinstance(v, str) and v.strip() for v in value)
        and len(set(value)) == len(value)
    )


def _type_words(kind: type | tuple[type, ...]) -> str:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    return " or ".join(k.__name__ for k in kinds)
