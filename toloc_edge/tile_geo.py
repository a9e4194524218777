"""Local x, y -> lat, lon near tile centres, by a first-order expansion around each centre.

`LocalFrame.to_latlon` is exact but costs ~0.5 ms for one point (many small numpy steps); a query's position
is its top-1 tile's centre plus an offset of at most ~25 m, where the expansion (1 m finite differences of the
exact projection) stays within 0.2 mm of it. Per-tile terms are computed once: for every tile at warm-up when
the bundle is small, else on a tile's first use (a dict write, safe under the GIL; a race computes twice).
"""

from __future__ import annotations

import numpy as np

from toloc_edge.geo import LocalFrame

EAGER_MAX_TILES = 20_000
_FEW_TILES = 8


class TileGeo:
    """Per-tile (lat, lon) of the centre and its derivatives in degrees per metre east and north."""

    def __init__(self, frame: LocalFrame, centres_xy_m: np.ndarray) -> None:
        self._frame = frame
        self._centres = centres_xy_m
        self._terms: dict[int, np.ndarray] = {}

    def _compute(self, tiles: np.ndarray) -> np.ndarray:
        """[k, 3, 2]: centre (lat, lon), d/dx, d/dy for the given tiles."""
        c = self._centres[tiles]
        east, north = np.array([1.0, 0.0]), np.array([0.0, 1.0])
        pts = np.concatenate([c, c + east, c + north])
        ll = self._frame.to_latlon(pts).reshape(3, len(tiles), 2)
        return np.stack([ll[0], ll[1] - ll[0], ll[2] - ll[0]], axis=1)

    def precompute(self) -> None:
        """Compute every tile's terms now, if the bundle is small enough for that to be quick."""
        if len(self._centres) <= EAGER_MAX_TILES and not self._terms:
            tiles = np.arange(len(self._centres))
            self._terms.update(zip(tiles.tolist(), self._compute(tiles), strict=True))

    def _terms_of(self, tile: int) -> np.ndarray:
        terms = self._terms.get(tile)
        if terms is None:
            terms = self._compute(np.array([tile]))[0]
            self._terms[tile] = terms
        return terms

    def latlon(self, tile: int, offset_m: np.ndarray) -> tuple[float, float]:
        """(lat, lon) degrees of the tile's centre moved by offset_m (east, north)."""
        return self.latlon_many([tile], np.asarray(offset_m, dtype=np.float64).reshape(1, 2))[0]

    def latlon_many(self, tiles: list[int], offsets_m: np.ndarray) -> list[tuple[float, float]]:
        """latlon() of each tile [n] moved by its offset [n, 2], in one set of array operations."""
        if len(tiles) <= _FEW_TILES:  # a query's places: the same arithmetic in Python floats
            out = []
            for tile, (dx, dy) in zip(tiles, offsets_m.tolist(), strict=True):
                (lat0, lon0), (lat_x, lon_x), (lat_y, lon_y) = self._terms_of(tile).tolist()
                out.append((lat0 + dx * lat_x + dy * lat_y, lon0 + dx * lon_x + dy * lon_y))
            return out
        terms = np.stack([self._terms_of(tile) for tile in tiles])  # [n, 3, 2]
        lat_lon = terms[:, 0] + offsets_m[:, :1] * terms[:, 1] + offsets_m[:, 1:] * terms[:, 2]
        return [(float(lat), float(lon)) for lat, lon in lat_lon.tolist()]
