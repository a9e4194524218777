"""Product quantization of the per-tile PE memory: each C-wide token becomes S one-byte codes.

The token is cut into S sub-vectors of C / S values; each sub-space has its own codebook of 256 centroids,
fitted by k-means over the database's tokens. The bundle stores the codes uint8 [Z, M, S] and the codebooks
float16 [S, 256, C / S]; the runtime decodes only the retrieved tile (toloc_edge.bundle.reader.memory_f32).
numpy only.
"""

from __future__ import annotations

import numpy as np

CENTROIDS = 256
KMEANS_ITERATIONS = 12
# Tokens sampled to fit the codebooks; encoding then uses every token.
FIT_SAMPLE = 65_536
_CHUNK = 16_384


def _nearest(points: np.ndarray, centroids: np.ndarray) -> np.ndarray:
    """Index of the nearest centroid [N] for points [N, d] (squared L2), chunked to bound memory."""
    c_sq = np.einsum("kd,kd->k", centroids, centroids)
    out = np.empty(points.shape[0], dtype=np.int64)
    for start in range(0, points.shape[0], _CHUNK):
        block = points[start : start + _CHUNK]
        out[start : start + _CHUNK] = np.argmin(c_sq[None, :] - 2.0 * block @ centroids.T, axis=1)
    return out


def _kmeans(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """CENTROIDS centroids of points [N, d] by Lloyd's iterations from a random sample; empty ones re-seeded."""
    k = min(CENTROIDS, points.shape[0])
    centroids = points[rng.choice(points.shape[0], size=k, replace=False)].copy()
    for _ in range(KMEANS_ITERATIONS):
        assign = _nearest(points, centroids)
        counts = np.bincount(assign, minlength=k)
        sums = np.zeros_like(centroids)
        np.add.at(sums, assign, points)
        empty = counts == 0
        centroids[~empty] = sums[~empty] / counts[~empty, None]
        centroids[empty] = points[rng.choice(points.shape[0], size=int(empty.sum()), replace=False)]
    if k < CENTROIDS:
        centroids = np.concatenate([centroids, np.repeat(centroids[:1], CENTROIDS - k, axis=0)])
    return centroids


def fit_encode(memory: np.ndarray, subspaces: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(codes uint8 [Z, M, S], codebooks float16 [S, 256, C / S]) of memory float32 [Z, M, C].

    The codebooks are rounded to float16 before the tokens are encoded, so each code is nearest in the stored book.
    """
    z, m, c = memory.shape
    if c % subspaces:
        raise ValueError(f"memory width {c} is not a multiple of {subspaces} sub-spaces")
    width = c // subspaces
    tokens = np.asarray(memory, dtype=np.float32).reshape(z * m, subspaces, width)
    rng = np.random.default_rng(seed)
    sample = tokens[rng.choice(tokens.shape[0], size=min(FIT_SAMPLE, tokens.shape[0]), replace=False)]
    fitted = np.stack([_kmeans(np.ascontiguousarray(sample[:, j]), rng) for j in range(subspaces)])
    codebooks = fitted.astype(np.float16)
    stored = codebooks.astype(np.float32)
    codes = np.stack([_nearest(np.ascontiguousarray(tokens[:, j]), stored[j]) for j in range(subspaces)], axis=1)
    return codes.astype(np.uint8).reshape(z, m, subspaces), codebooks
