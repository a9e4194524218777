"""The one home of coordinates: WGS84 <-> local metric frame, and local frame <-> raster pixels.

Local frame: an East-North-Up tangent plane at the map's origin; x = east, y = north, in metres.
Raster: row 0 is the northern edge and rows grow southwards; column 0 is the western edge and columns grow
eastwards. A pixel (row, col) covers [x_min + col / ppm, x_min + (col + 1) / ppm) in x and
(y_max - (row + 1) / ppm, y_max - row / ppm] in y.

numpy only, so the on-device runtime and the build side share this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

WGS84_A_M = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)


def _geodetic_to_ecef(lat_deg: np.ndarray, lon_deg: np.ndarray, h_m: np.ndarray) -> np.ndarray:
    lat = np.radians(lat_deg)
    lon = np.radians(lon_deg)
    n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
    x = (n + h_m) * np.cos(lat) * np.cos(lon)
    y = (n + h_m) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h_m) * np.sin(lat)
    return np.stack([x, y, z], axis=-1)


def _ecef_to_geodetic(ecef: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bowring's closed form, refined by two fixed-point steps: sub-micrometre at city scale."""
    x, y, z = ecef[..., 0], ecef[..., 1], ecef[..., 2]
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(3):
        n = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat) ** 2)
        h = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1.0 - WGS84_E2 * n / (n + h)))
    return np.degrees(lat), np.degrees(lon)


@dataclass(frozen=True)
class LocalFrame:
    """East-North-Up tangent plane at (origin_lat_deg, origin_lon_deg) on the WGS84 ellipsoid, height 0."""

    origin_lat_deg: float
    origin_lon_deg: float

    @cached_property
    def _rotation(self) -> np.ndarray:
        lat = np.radians(self.origin_lat_deg)
        lon = np.radians(self.origin_lon_deg)
        sl, cl = np.sin(lat), np.cos(lat)
        so, co = np.sin(lon), np.cos(lon)
        return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])

    @cached_property
    def _origin_ecef(self) -> np.ndarray:
        return _geodetic_to_ecef(np.asarray(self.origin_lat_deg), np.asarray(self.origin_lon_deg), np.asarray(0.0))

    def to_xy(self, lat_deg: np.ndarray | float, lon_deg: np.ndarray | float) -> np.ndarray:
        """Project WGS84 latitude/longitude (degrees) to local (x east, y north) metres, shape [..., 2]."""
        lat = np.asarray(lat_deg, dtype=np.float64)
        lon = np.asarray(lon_deg, dtype=np.float64)
        ecef = _geodetic_to_ecef(lat, lon, np.zeros_like(lat))
        enu = (ecef - self._origin_ecef) @ self._rotation.T
        return enu[..., :2]

    def to_latlon(self, xy_m: np.ndarray) -> np.ndarray:
        """Unproject local (x, y) metres on the tangent plane (up = 0) to [..., 2] (lat, lon) degrees.

        The point is taken on the tangent plane itself, so to_latlon(to_xy(p)) returns p to well under 1 mm
        at city scale (the ellipsoid drops only ~0.3 m below the plane 2 km out, along the vertical).
        """
        xy = np.asarray(xy_m, dtype=np.float64)
        lat0 = np.radians(self.origin_lat_deg)
        n0 = WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * np.sin(lat0) ** 2)
        r_approx = n0
        up = -(xy[..., 0] ** 2 + xy[..., 1] ** 2) / (2.0 * r_approx)
        enu = np.stack([xy[..., 0], xy[..., 1], up], axis=-1)
        for _ in range(2):
            ecef = enu @ self._rotation + self._origin_ecef
            lat, lon = _ecef_to_geodetic(ecef)
            back = self.to_xy(lat, lon)
            enu = enu.copy()
            enu[..., 0] += xy[..., 0] - back[..., 0]
            enu[..., 1] += xy[..., 1] - back[..., 1]
        ecef = enu @ self._rotation + self._origin_ecef
        lat, lon = _ecef_to_geodetic(ecef)
        return np.stack([lat, lon], axis=-1)


@dataclass(frozen=True)
class RasterGrid:
    """A north-up pixel grid in the local frame: its north-west corner, resolution and size."""

    x_min_m: float
    y_max_m: float
    px_per_m: float
    rows: int
    cols: int

    def xy_to_pixel(self, xy_m: np.ndarray) -> np.ndarray:
        """Local (x, y) metres -> integer (row, col) of the pixel that contains the point, shape [..., 2]."""
        xy = np.asarray(xy_m, dtype=np.float64)
        col = np.floor((xy[..., 0] - self.x_min_m) * self.px_per_m)
        row = np.floor((self.y_max_m - xy[..., 1]) * self.px_per_m)
        return np.stack([row, col], axis=-1).astype(np.int64)

    def pixel_centre_xy(self, rowcol: np.ndarray) -> np.ndarray:
        """Integer (row, col) -> local (x, y) metres of the pixel's centre."""
        rc = np.asarray(rowcol, dtype=np.float64)
        x = self.x_min_m + (rc[..., 1] + 0.5) / self.px_per_m
        y = self.y_max_m - (rc[..., 0] + 0.5) / self.px_per_m
        return np.stack([x, y], axis=-1)

    def window(self, centre_xy_m: tuple[float, float], size_px: int) -> tuple[int, int]:
        """(row0, col0) of the size_px x size_px window whose centre is the pixel corner nearest centre_xy_m."""
        col_c = round((centre_xy_m[0] - self.x_min_m) * self.px_per_m)
        row_c = round((self.y_max_m - centre_xy_m[1]) * self.px_per_m)
        return row_c - size_px // 2, col_c - size_px // 2
