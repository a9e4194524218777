"""Reader of .tolb bundles: checks header, limits and shapes on open, then maps arrays without copying.

Opening reads the prefix and the manifest only, so it costs the same at 1K tiles as at 1M. Each payload's sha256
(and, for float arrays, finiteness) is checked on its first use, before any byte of it is handed out, and
`Bundle.verify_payloads` checks them all at once (`bundle verify`, the writer): a corrupt payload is refused
before use with the same one-line BundleError either way.
"""

from __future__ import annotations

import contextlib
import hashlib
import mmap
import os
import struct
import threading
from pathlib import Path
from types import TracebackType

import msgpack
import numpy as np

from toloc_edge.bundle import schema as s
from toloc_edge.bundle.contract import PayloadSpec, check_manifest, payload_specs
from toloc_edge.errors import BundleError
from toloc_edge.geo import LocalFrame

# Tiles per finiteness check, so the check's scratch memory stays small beside the mapped file.
_FINITE_CHUNK = 256
# The float arrays whose values must be finite (int8 and uint8 arrays are finite by construction).
_FINITE_ARRAYS = (s.D_O, s.PE_MEMORY_SCALE, s.PE_MEMORY_CODEBOOK, s.TILE_CENTRES, s.PE_MEMORY)


def _refuse_ext(code: int, data: bytes) -> object:
    raise BundleError(f"bundle manifest holds a msgpack ext type ({code}), which this reader refuses")


def data_start(manifest_len: int) -> int:
    """Offset of the first payload byte: the end of the manifest rounded up to the alignment."""
    end = s.PREFIX_BYTES + manifest_len
    return -(-end // s.ALIGN) * s.ALIGN


def decode_manifest(raw: bytes) -> object:
    """Unpack the manifest with tight limits, no ext types, no timestamps; one-line BundleError otherwise."""
    try:
        return msgpack.unpackb(
            raw,
            raw=False,
            use_list=True,
            strict_map_key=True,
            ext_hook=_refuse_ext,
            timestamp=0,
            max_str_len=s.MAX_STR_LEN,
            max_bin_len=s.MAX_BIN_LEN,
            max_array_len=s.MAX_ARRAY_LEN,
            max_map_len=s.MAX_MAP_LEN,
            max_ext_len=s.MAX_EXT_LEN,
        )
    except BundleError:
        raise
    except Exception as exc:
        raise BundleError(f"bundle manifest is not valid msgpack ({type(exc).__name__})") from None


class Bundle:
    """An open bundle whose manifest passed the contract: read-only array views into the mapped file and its blobs,
    each payload checked (sha256, finite values) on its first use."""

    def __init__(self, path: Path, mm: mmap.mmap, manifest: dict, specs: dict[str, PayloadSpec]) -> None:
        self.path = path
        self.manifest = manifest
        self._mm: mmap.mmap | None = mm
        self._specs = specs
        self._arrays: dict[str, np.ndarray] = {}
        self._codebooks: tuple[np.ndarray, np.ndarray] | None = None
        self._checked: set[str] = set()
        # one thread checks a payload while the others wait: a Localizer serves many threads
        self._check_lock = threading.Lock()

    def _map(self) -> mmap.mmap:
        if self._mm is None:
            raise BundleError(f"bundle {self.path} is closed")
        return self._mm

    def _spec(self, name: str, kind: str) -> PayloadSpec:
        """The entry of payload `name` of this kind, its bytes checked once before the first use."""
        spec = self._specs.get(name)
        if spec is None or spec.kind != kind:
            raise BundleError(f"bundle has no {kind} named {name!r}")
        if name not in self._checked:
            with self._check_lock:
                if name not in self._checked:
                    _check_payload(self._map(), spec)
                    self._checked.add(name)
        return spec

    def verify_payloads(self) -> None:
        """Check every payload's sha256 and values now, in file order (what `bundle verify` and the writer run)."""
        for name in self.names():
            self._spec(name, self._specs[name].kind)

    def names(self) -> list[str]:
        """Names of every payload, in file order."""
        return [p.name for p in sorted(self._specs.values(), key=lambda p: p.offset)]

    def payload(self, name: str) -> PayloadSpec:
        """The manifest entry of one payload (its bytes are not read)."""
        spec = self._specs.get(name)
        if spec is None:
            raise BundleError(f"bundle has no payload named {name!r}")
        return spec

    def array(self, name: str) -> np.ndarray:
        """A read-only, zero-copy view of one array payload."""
        if name not in self._arrays:
            spec = self._spec(name, s.KIND_ARRAY)
            count = spec.length // np.dtype(spec.dtype).itemsize
            view = np.frombuffer(self._map(), dtype=np.dtype(spec.dtype), count=count, offset=spec.offset)
            self._arrays[name] = view.reshape(spec.shape)
        return self._arrays[name]

    def blob(self, name: str) -> bytes:
        """The bytes of one blob payload (a copy: ONNX graphs and the tokenizer JSON are small)."""
        spec = self._spec(name, s.KIND_BLOB)
        return self._map()[spec.offset : spec.offset + spec.length]

    def blob_view(self, name: str) -> memoryview:
        """One blob payload without a copy: a read-only view of the mapped file, valid while the bundle is open."""
        spec = self._spec(name, s.KIND_BLOB)
        return memoryview(self._map())[spec.offset : spec.offset + spec.length]

    @property
    def frame(self) -> LocalFrame:
        """The local ENU frame the tile centres are expressed in."""
        geo = self.manifest["geo"]
        return LocalFrame(float(geo["origin_lat_deg"]), float(geo["origin_lon_deg"]))

    @property
    def num_tiles(self) -> int:
        """Z, the number of database tiles."""
        return self._specs[s.D_O].shape[0]

    def memory_dims(self) -> tuple[int, int]:
        """(M, C) of the per-tile memory the TOA graph takes, however it is stored."""
        patches, width = self._specs[s.PE_MEMORY].shape[1:]
        if s.PE_MEMORY_CODEBOOK in self._specs:
            width = width * self._specs[s.PE_MEMORY_CODEBOOK].shape[2]
        return patches, width

    def memory_f32(self, tile_indices: np.ndarray | list[int]) -> np.ndarray:
        """The PE head's memory of the given tiles as float32 [k, M, C]: dequantized when stored int8, decoded
        from the codebooks when stored as product-quantization codes."""
        idx = np.asarray(tile_indices, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= self.num_tiles):
            raise IndexError(f"tile index out of range [0, {self.num_tiles})")
        if s.PE_MEMORY_CODEBOOK in self._specs:
            books, book_starts = self.stacked_codebooks()
            codes = self.array(s.PE_MEMORY)[idx]
            # One take over the stacked codebooks (row j * 256 + code): 5x faster than a two-axis gather.
            return books.take(codes.astype(np.intp) + book_starts, axis=0).reshape(*codes.shape[:2], -1)
        features = self.array(s.PE_MEMORY)[idx].astype(np.float32)
        if s.PE_MEMORY_SCALE in self._specs:
            features *= self.array(s.PE_MEMORY_SCALE)[idx][:, None, None]
        return features

    def stacked_codebooks(self) -> tuple[np.ndarray, np.ndarray]:
        """(every codebook's rows stacked, float32 [J * 256, C / J]; the first row of each codebook [J]), made on
        the first decode and kept: a query then gathers float32 rows directly."""
        if self._codebooks is None:
            books = self.array(s.PE_MEMORY_CODEBOOK)
            stacked = np.ascontiguousarray(books.reshape(-1, books.shape[2]), dtype=np.float32)
            self._codebooks = (stacked, np.arange(books.shape[0], dtype=np.intp) * books.shape[1])
        return self._codebooks

    def close(self) -> None:
        """Release the mapping; views handed out earlier keep it alive until they are dropped."""
        self._arrays.clear()
        if self._mm is not None:
            # An array view may still export the buffer; the mapping then closes when the view goes.
            with contextlib.suppress(BufferError):
                self._mm.close()
            self._mm = None

    def __enter__(self) -> Bundle:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _read_header(mm: mmap.mmap, size: int) -> tuple[dict, int]:
    if size < s.PREFIX_BYTES or mm[: len(s.MAGIC)] != s.MAGIC:
        raise BundleError("not a .tolb bundle (bad magic)")
    (manifest_len,) = struct.unpack("<Q", mm[len(s.MAGIC) : len(s.MAGIC) + s.LENGTH_BYTES])
    if manifest_len > s.MAX_MANIFEST_BYTES:
        raise BundleError(f"bundle manifest length {manifest_len} exceeds the limit of {s.MAX_MANIFEST_BYTES}")
    if s.PREFIX_BYTES + manifest_len > size:
        raise BundleError(f"bundle is truncated: manifest of {manifest_len} bytes in a file of {size}")
    raw = mm[s.PREFIX_BYTES : s.PREFIX_BYTES + manifest_len]
    if hashlib.sha256(raw).digest() != mm[s.PREFIX_BYTES - s.DIGEST_BYTES : s.PREFIX_BYTES]:
        raise BundleError("bundle manifest fails its sha256 check (corrupt file)")
    manifest = check_manifest(decode_manifest(raw))
    return manifest, manifest_len


def _check_payload(mm: mmap.mmap, spec: PayloadSpec) -> None:
    """Refuse a payload whose bytes fail their sha256, or a float array holding NaN or infinity."""
    view = memoryview(mm)
    try:
        digest = hashlib.sha256(view[spec.offset : spec.offset + spec.length]).hexdigest()
    finally:
        view.release()
    if digest != spec.sha256:
        raise BundleError(f"bundle payload {spec.name!r} fails its sha256 check (corrupt file)")
    if spec.name not in _FINITE_ARRAYS or spec.dtype in ("|i1", "|u1"):
        return
    count = spec.length // np.dtype(spec.dtype).itemsize
    values = np.frombuffer(mm, dtype=np.dtype(spec.dtype), count=count, offset=spec.offset).reshape(spec.shape)
    for start in range(0, values.shape[0], _FINITE_CHUNK):
        if not np.isfinite(values[start : start + _FINITE_CHUNK]).all():
            raise BundleError(f"bundle array {spec.name!r} holds NaN or infinity")
    if spec.name == s.PE_MEMORY_SCALE and not (values > 0).all():
        raise BundleError(f"bundle array {s.PE_MEMORY_SCALE!r} must be positive")
    del values


def open_bundle(path: str | os.PathLike[str]) -> Bundle:
    """Open a bundle: header, limits, manifest sha256 and contract, payload table (no payload byte is read: each is
    checked on first use, or all by Bundle.verify_payloads); BundleError names any fault."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size < s.PREFIX_BYTES:
                raise BundleError(f"not a .tolb bundle: {path} has only {size} bytes")
            mm = mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
    except OSError as exc:
        raise BundleError(f"cannot read bundle {path}: {exc.strerror or exc}") from None
    try:
        manifest, manifest_len = _read_header(mm, size)
        specs = payload_specs(manifest, data_start(manifest_len), size)
    except BaseException:
        mm.close()
        raise
    return Bundle(path, mm, manifest, specs)
