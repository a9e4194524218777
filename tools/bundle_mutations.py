"""Seeded mutations of a valid bundle, and the rule for judging how the reader met each (fuzzing, issue 4.2).

A mutation is refused (BundleError), or loads; a load must give back exactly the original payloads. Anything
else is a reader bug.
"""

from __future__ import annotations

import hashlib
import struct
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path

import msgpack
import numpy as np

from export.bundle_writer import write_bundle
from toloc_edge.bundle import schema as s
from toloc_edge.bundle.graphs import check_graphs
from toloc_edge.bundle.reader import Bundle, data_start, open_bundle
from toloc_edge.errors import BundleError
from tools.bundle_fixture import fixture_payloads, text_graph, toa_graph

REFUSED, LOADED, WARNED = "refused", "loaded", "loaded_with_warning"
Mutation = tuple[str, bytes]


def base_bundle(path: Path, **kwargs: object) -> bytes:
    """Write the fixture bundle to `path` and return its bytes: the seed every mutation starts from."""
    fields, arrays, blobs = fixture_payloads(**kwargs)  # type: ignore[arg-type]
    write_bundle(path, fields, arrays, blobs)
    return path.read_bytes()


def split_manifest(data: bytes) -> tuple[dict, int]:
    (length,) = struct.unpack("<Q", data[len(s.MAGIC) : len(s.MAGIC) + s.LENGTH_BYTES])
    return msgpack.unpackb(data[s.PREFIX_BYTES : s.PREFIX_BYTES + length], raw=False), length


def rewrite_manifest(data: bytes, manifest: object, length_field: int | None = None) -> bytes:
    """Re-encode the manifest (checksum honest) in place; payloads keep their offsets if it still fits, else all
    of them move on by whole alignment steps, their offsets in a well-formed payload table with them (so the edit
    is the only lie, whatever slack the manifest had)."""
    _, old_len = split_manifest(data)
    body = data[data_start(old_len) :]
    start = data_start(old_len)
    raw = msgpack.packb(manifest, use_bin_type=True)
    while data_start(len(raw)) > start and _payload_table(manifest):
        step = data_start(len(raw)) - start
        start += step
        manifest = {**manifest, "payloads": [{**e, "offset": e["offset"] + step} for e in manifest["payloads"]]}
        raw = msgpack.packb(manifest, use_bin_type=True)
    pad = max(0, start - s.PREFIX_BYTES - len(raw))
    length = len(raw) if length_field is None else length_field
    header = s.MAGIC + struct.pack("<Q", length) + hashlib.sha256(raw).digest()
    return header + raw + b"\0" * pad + body


def _payload_table(manifest: object) -> bool:
    """Whether the manifest has a payload table whose offsets can be moved (a list of entries with int offsets)."""
    entries = manifest.get("payloads") if isinstance(manifest, dict) else None
    return isinstance(entries, list) and all(
        isinstance(e, dict) and isinstance(e.get("offset"), int) and not isinstance(e.get("offset"), bool)
        for e in entries
    )


def truncations(data: bytes) -> list[Mutation]:
    """Cut the file at every section boundary and one byte either side."""
    manifest, length = split_manifest(data)
    cuts = {0, 4, len(s.MAGIC), s.PREFIX_BYTES - 1, s.PREFIX_BYTES, s.PREFIX_BYTES + length // 2}
    cuts |= {s.PREFIX_BYTES + length, data_start(length), len(data) - 1}
    for entry in manifest["payloads"]:
        cuts |= {entry["offset"], entry["offset"] + 1, entry["offset"] + entry["length"] - 1}
    return [(f"truncate@{c}", data[:c]) for c in sorted(cuts) if 0 <= c < len(data)]


def bit_flips(data: bytes, rng: np.random.Generator) -> Mutation:
    """Flip 1 to 8 random bits anywhere in the file."""
    buf = bytearray(data)
    for pos in rng.integers(0, len(buf), size=int(rng.integers(1, 9))):
        buf[pos] ^= 1 << int(rng.integers(0, 8))
    return "bit_flip", bytes(buf)


def _entry_lie(rng: np.random.Generator, entry: dict, others: list[dict]) -> str:
    """Change one field of a payload entry so it lies about the bytes it describes."""
    lies: list[tuple[str, Callable[[], object]]] = [
        ("shape", lambda: [d + int(rng.integers(1, 3)) for d in entry["shape"]] or [1]),
        ("shape", lambda: [1 << 40, *entry["shape"][1:]]),
        ("shape", lambda: [-1, *entry["shape"][1:]]),
        ("shape", lambda: [1] * (s.MAX_NDIM + 1)),
        ("offset", lambda: entry["offset"] + int(rng.integers(1, 64))),
        ("offset", lambda: 1 << 62),
        ("offset", lambda: others[int(rng.integers(0, len(others)))]["offset"]),
        ("offset", lambda: -64),
        ("length", lambda: entry["length"] * 2 + 64),
        ("length", lambda: entry["length"] - 1),
        ("dtype", lambda: [">f4", "|O", "<c8", "<f4", "|i1", "<U4", "|b1", 7][int(rng.integers(0, 8))]),
        ("kind", lambda: ["array", "blob", "pickle", None][int(rng.integers(0, 4))]),
        ("sha256", lambda: hashlib.sha256(b"x").hexdigest()),
        ("name", lambda: others[int(rng.integers(0, len(others)))]["name"]),
    ]
    key, value = lies[int(rng.integers(0, len(lies)))]
    entry[key] = value()
    return key


def _manifest_lie(rng: np.random.Generator, manifest: dict) -> str:
    """Change a top-level field: versions, format, geo, tokenizer, a dropped key, an ext type or bin."""
    choice = int(rng.integers(0, 10))
    if choice == 0:
        manifest["schema_version"] = [s.SCHEMA_MAJOR + 1, 0]
    elif choice == 1:
        manifest["schema_version"] = [s.SCHEMA_MAJOR, s.SCHEMA_MINOR + 1]
    elif choice == 2:
        manifest["format"] = "pickle"
    elif choice == 3:
        manifest["geo"]["origin_lat_deg"] = float("nan")
    elif choice == 4:
        manifest["tokenizer"]["context_length"] = 1 << 20
    elif choice == 5:
        manifest.pop(sorted(manifest)[int(rng.integers(0, len(manifest)))])
    elif choice == 6:
        manifest["metrics"] = msgpack.ExtType(42, b"\x80\x04K\x01.")
    elif choice == 7:
        manifest["metrics"] = b"\x00" * 16
    elif choice == 8:
        manifest["payloads"] = manifest["payloads"] * (s.MAX_PAYLOADS // len(manifest["payloads"]) + 1)
    else:
        nested: object = 0
        for _ in range(s.MAX_MANIFEST_DEPTH + 4):
            nested = [nested]
        manifest["metrics"] = {"deep": nested}
    return f"manifest_{choice}"


def lying_header(data: bytes, rng: np.random.Generator) -> Mutation:
    """A well-formed msgpack manifest that lies about payloads, versions or its own length."""
    manifest, length = split_manifest(data)
    roll = rng.random()
    if roll < 0.6:
        entry = manifest["payloads"][int(rng.integers(0, len(manifest["payloads"])))]
        return f"lie_{_entry_lie(rng, entry, manifest['payloads'])}", rewrite_manifest(data, manifest)
    if roll < 0.9:
        return f"lie_{_manifest_lie(rng, manifest)}", rewrite_manifest(data, manifest)
    bogus = [length + 1, length - 1, 1 << 40, 0, len(data)][int(rng.integers(0, 5))]
    return "lie_manifest_length", rewrite_manifest(data, manifest, length_field=bogus)


def _rehash(data: bytes, blobs: dict[str, bytes]) -> bytes:
    """Replace blobs and rewrite offsets, lengths and checksums honestly, so only the graphs are wrong."""
    manifest, _ = split_manifest(data)
    fields = {k: v for k, v in manifest.items() if k not in s.WRITER_KEYS}
    arrays, old_blobs = {}, {}
    for e in manifest["payloads"]:
        raw = data[e["offset"] : e["offset"] + e["length"]]
        if e["kind"] == s.KIND_ARRAY:
            arrays[e["name"]] = np.frombuffer(raw, dtype=e["dtype"]).reshape(e["shape"])
        else:
            old_blobs[e["name"]] = raw
    old_blobs.update(blobs)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "rehash.tolb"
        write_bundle(path, fields, arrays, old_blobs, load_check=False)
        return path.read_bytes()


def graph_swaps(data: bytes, rng: np.random.Generator) -> Mutation:
    """Honestly checksummed bundles whose graphs do not fit: swapped, wrong dims, fixed batch, garbage."""
    manifest, _ = split_manifest(data)
    blob = {e["name"]: data[e["offset"] : e["offset"] + e["length"]] for e in manifest["payloads"]}
    cfg = manifest["model_config"]
    dim, hidden, q, ch = cfg["dim"], cfg["hidden"], cfg["q"], cfg["channels"]
    context = manifest["tokenizer"]["context_length"]
    choice = int(rng.integers(0, 5))
    if choice == 0:
        new = {s.TEXT_GRAPH: blob[s.TOA_GRAPH], s.TOA_GRAPH: blob[s.TEXT_GRAPH]}
    elif choice == 1:
        new = {s.TEXT_GRAPH: text_graph(64, context + 1, dim, hidden)}
    elif choice == 2:
        new = {s.TOA_GRAPH: toa_graph(dim, hidden, q * q, ch + 1)}
    elif choice == 3:
        new = {s.TEXT_GRAPH: text_graph(64, context, dim + 1, hidden)}
    else:
        graph = bytearray(blob[s.TOA_GRAPH])
        for pos in rng.integers(0, len(graph), size=4):
            graph[pos] ^= 0xFF
        new = {s.TOA_GRAPH: bytes(graph)}
    return f"graph_{choice}", _rehash(data, new)


def verify_mutated(path: Path) -> tuple[str, Bundle | None]:
    """Open, checksum and graph-check a bundle: (REFUSED, None), or (LOADED or WARNED, the open bundle)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            bundle = open_bundle(path)
        except BundleError:
            return REFUSED, None
        try:
            bundle.verify_payloads()
            check_graphs(bundle)
        except BundleError:
            bundle.close()
            return REFUSED, None
    return (WARNED if caught else LOADED), bundle


def outcome(path: Path, original: dict[str, bytes] | None, manifest: dict | None = None) -> str:
    """Open and verify the bundle at `path`: REFUSED, LOADED or WARNED; AssertionError if a load lies.

    A load must give back the original payloads (unless None: a graph was replaced on purpose), and the
    original manifest when one is given.
    """
    status, bundle = verify_mutated(path)
    if bundle is not None:
        with bundle:
            if manifest is not None and bundle.manifest != manifest:
                raise AssertionError("bundle loaded with its manifest altered")
            if original is not None and payloads_of(bundle) != original:
                raise AssertionError("bundle loaded with a payload altered")
    return status


def payloads_of(bundle: Bundle) -> dict[str, bytes]:
    """Every payload of an open bundle by name, as raw bytes."""
    return {
        n: bundle.blob(n) if bundle.payload(n).kind == s.KIND_BLOB else bundle.array(n).tobytes()
        for n in bundle.names()
    }


def payload_bytes(path: Path) -> dict[str, bytes]:
    """Every payload of a valid bundle by name, as raw bytes."""
    with open_bundle(path) as bundle:
        return payloads_of(bundle)


def mutation(data: bytes, rng: np.random.Generator) -> Mutation:
    """One random mutation: bit flips, a lying header or an ill-fitting graph."""
    roll = rng.random()
    if roll < 0.5:
        return bit_flips(data, rng)
    if roll < 0.9:
        return lying_header(data, rng)
    return graph_swaps(data, rng)
