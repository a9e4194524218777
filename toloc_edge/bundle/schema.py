"""The one home of the .tolb bundle schema: format name, version, layout constants, limits and dtypes.

File layout: MAGIC (8 bytes) | manifest length (uint64 little-endian) | sha256 of the manifest (32 bytes) |
msgpack manifest | payloads. The manifest checksum turns any flipped manifest bit into a refusal. Each payload
starts on an ALIGN-byte boundary at or after the end of the manifest and is stored raw (arrays little-endian,
C order), so the reader maps it without copying. Payloads stay outside msgpack because a msgpack `bin` over
100 MiB fails in a default Unpacker.
"""

from __future__ import annotations

from dataclasses import dataclass

FORMAT_NAME = "toloc-bundle"
SCHEMA_MAJOR = 2  # 2: the PE head's per-tile memory replaces F_O (TOA self-attention done at export)
# 2.1: optional tokenizer.fixed_prefix_ids (the text graph skips those rows); 2.2: PQ memory; 2.3: description
# grid format 3 (the search index itself), int8 d_O rows, float16 PQ codebooks, float32 centres, int32 tile ids;
# 2.4: the two graphs name their insides apart (GRAPH_NAMESPACES), so the runtime may join them into one session
SCHEMA_MINOR = 4

MAGIC = b"TOLB\r\n\x1a\n"
LENGTH_BYTES = 8
DIGEST_BYTES = 32
PREFIX_BYTES = len(MAGIC) + LENGTH_BYTES + DIGEST_BYTES
ALIGN = 64
PROJECTION = "enu-wgs84"

# Limits, checked against the file size before anything is allocated.
MAX_MANIFEST_BYTES = 4 * 1024 * 1024
MAX_PAYLOADS = 32
MAX_NDIM = 4
MAX_DIM = 1 << 28
MAX_PAYLOAD_BYTES = 1 << 34
MAX_NAME_CHARS = 64
MAX_MANIFEST_DEPTH = 16
# msgpack Unpacker limits: the manifest holds only short strings, small lists and maps, and no bin at all.
MAX_STR_LEN = 1 << 20
MAX_BIN_LEN = 0
MAX_ARRAY_LEN = 1 << 16
MAX_MAP_LEN = 1 << 12
# Small ext payloads reach ext_hook, which refuses them by name; larger ones fail in the Unpacker.
MAX_EXT_LEN = 64

# Little-endian numeric dtypes a payload array may have (numpy `dtype.str` spelling).
DTYPE_WHITELIST = frozenset({"|u1", "|i1", "<i4", "<i8", "<f2", "<f4", "<f8"})

KIND_ARRAY = "array"
KIND_BLOB = "blob"
PAYLOAD_KEYS = frozenset({"name", "kind", "dtype", "shape", "offset", "length", "sha256"})

TOKENIZER = "tokenizer.json"
TEXT_GRAPH = "text.onnx"
TOA_GRAPH = "toa.onnx"
# The prefix of every node, initializer and inner value name of each graph (inputs and outputs keep theirs)
GRAPH_NAMESPACES = {TEXT_GRAPH: "text/", TOA_GRAPH: "toa/"}
# The graphs' dynamic batch axis: the runtime fixes it to 1 in its one-query sessions.
BATCH_AXIS = "batch"
D_O = "d_O"
PE_MEMORY = "pe_memory"  # [Z, M, C]: TOLocModel.pe_memory(F_O) of every tile
PE_MEMORY_SCALE = "pe_memory_scale"
# [S, 256, C / S] float32: product-quantization codebooks, present exactly when pe_memory is uint8 codes [Z, M, S]
PE_MEMORY_CODEBOOK = "pe_memory_codebook"
# How a writer may store the PE memory (`--quantize`), and the product-quantization codes per token of the PQ ones.
MEMORY_STORAGE = ("none", "fp16", "int8", "pq", "pq4")
PQ_CODES_PER_TOKEN = {"pq": 8, "pq4": 4}
TILE_CENTRES = "tile_centres_xy"
TILE_IDS = "tile_ids"  # optional: each bundle tile's id in the dataset it was exported from

DESCRIPTION_GRID = "description_grid.bin"  # optional: the place search's grid, with "description_grid"


@dataclass(frozen=True)
class PayloadRule:
    """What one named payload must be: blob or array, required or not, its dtypes and rank, whether its first
    axis is the tile axis Z, and the manifest entry that must come with it (present exactly when it is)."""

    kind: str
    required: bool = False
    dtypes: frozenset[str] = frozenset()
    ndim: int = 0
    per_tile: bool = False
    manifest_key: str | None = None


# The one registry of payload kinds: a new payload is declared here and nowhere else. Names not listed are
# carried (a newer minor version may add them) but never read.
PAYLOADS: dict[str, PayloadRule] = {
    TOKENIZER: PayloadRule(KIND_BLOB, required=True),
    TEXT_GRAPH: PayloadRule(KIND_BLOB, required=True),
    TOA_GRAPH: PayloadRule(KIND_BLOB, required=True),
    DESCRIPTION_GRID: PayloadRule(KIND_BLOB, manifest_key="description_grid"),
    # int8 rows carry no scale: the runtime widens every row to unit length (retrieval.widen_descriptors)
    D_O: PayloadRule(KIND_ARRAY, True, frozenset({"|i1", "<f2", "<f4"}), 2, per_tile=True),
    PE_MEMORY: PayloadRule(KIND_ARRAY, True, frozenset({"|u1", "|i1", "<f2", "<f4"}), 3, per_tile=True),
    # present exactly when pe_memory is int8
    PE_MEMORY_SCALE: PayloadRule(KIND_ARRAY, False, frozenset({"<f4"}), 1, per_tile=True),
    # present exactly when pe_memory is uint8 (product-quantization codes)
    PE_MEMORY_CODEBOOK: PayloadRule(KIND_ARRAY, False, frozenset({"<f2", "<f4"}), 3),
    # centres and ids are stored narrow where that is lossless (a lattice's centres fit float32 exactly)
    TILE_CENTRES: PayloadRule(KIND_ARRAY, True, frozenset({"<f4", "<f8"}), 2, per_tile=True),
    TILE_IDS: PayloadRule(KIND_ARRAY, False, frozenset({"<i4", "<i8"}), 1, per_tile=True),
}

# Manifest keys the writer fills itself; callers pass everything else in `manifest_fields`.
WRITER_KEYS = ("format", "schema_version", "writer_version", "payloads")
# Manifest keys the caller must supply, with the Python type each must have.
REQUIRED_FIELDS: dict[str, type | tuple[type, ...]] = {
    "backbone": str,
    "model_config": dict,
    "taxonomy_version": (int, str),
    "template_version": (int, str),
    "templates": dict,
    "tile_size_m": (int, float),
    "px_per_m": (int, float),
    "geo": dict,
    "metrics": dict,
    "tokenizer": dict,
}
MAX_CONTEXT_LENGTH = 1024
MAX_TOKEN_ID = (1 << 31) - 1
MAX_TILE_SIZE_M = 100_000.0
MAX_PX_PER_M = 1_000.0
# The text graph reads exactly five hints (T, N, S, W, E); class sets are uint64 bitmasks, so at most 64 classes.
NUM_DIRECTIONS = 5
MAX_CLASSES = 64
# The optional "confidence" fit: one weight per feature, in this order (toloc_edge.runtime.confidence_features).
CONFIDENCE_FEATURES = (
    "bias",
    "logit_posterior_near",
    "log_place_count",
    "log1p_spread_m",
    "answer_share",
    "log1p_named_classes",
    "loglik_per_named_class",
    "named_classes_short_of_terse",
)
# the fit before the terse speaker's feature (shipped until the fit saw nearest-1/2 texts): still used as fitted
NAMED_CONFIDENCE_FEATURES = CONFIDENCE_FEATURES[:7]
# the likelihood search's first fit (without how much the text names and how well it fits): still used as fitted
SHORT_CONFIDENCE_FEATURES = CONFIDENCE_FEATURES[:5]
# the fits the search states a confidence from
USABLE_CONFIDENCE_FEATURES = (CONFIDENCE_FEATURES, NAMED_CONFIDENCE_FEATURES, SHORT_CONFIDENCE_FEATURES)
# the features of the Jaccard search's fit (bundles before the observer model): still readable, not used
LEGACY_CONFIDENCE_FEATURES = ("bias", "log_place_count", "log1p_spread_m", "answer_share", "score")
