"""The local frame and the raster's pixel convention: x east, y north, rows grow south."""

from __future__ import annotations

import numpy as np

from toloc_edge.geo import LocalFrame, RasterGrid

HELSINKI = LocalFrame(60.1716, 24.9443)


def test_latlon_round_trip_is_under_a_millimetre_two_km_out() -> None:
    angles = np.radians(np.arange(0, 360, 15))
    xy = 2000.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    latlon = HELSINKI.to_latlon(xy)
    back = HELSINKI.to_xy(latlon[:, 0], latlon[:, 1])
    assert np.abs(back - xy).max() < 1e-3


def test_geodetic_round_trip_is_under_a_millimetre() -> None:
    lat, lon = 60.1716 + 0.018, 24.9443 - 0.036
    xy = HELSINKI.to_xy(lat, lon)
    again = HELSINKI.to_xy(*HELSINKI.to_latlon(xy))
    assert np.abs(again - xy).max() < 1e-3


def test_north_is_positive_y_and_east_is_positive_x() -> None:
    north = HELSINKI.to_xy(60.1716 + 0.001, 24.9443)
    east = HELSINKI.to_xy(60.1716, 24.9443 + 0.001)
    assert north[1] > 100 and abs(north[0]) < 0.01
    assert east[0] > 50 and abs(east[1]) < 0.1
    assert np.allclose(HELSINKI.to_xy(60.1716, 24.9443), 0.0, atol=1e-9)


def test_metre_of_latitude_matches_the_ellipsoid() -> None:
    one_degree_m = HELSINKI.to_xy(60.1716 + 0.5, 24.9443)[1] - HELSINKI.to_xy(60.1716 - 0.5, 24.9443)[1]
    assert abs(one_degree_m - 111_420) < 60


def test_raster_rows_grow_south_and_columns_grow_east() -> None:
    grid = RasterGrid(x_min_m=-10.0, y_max_m=10.0, px_per_m=4.0, rows=80, cols=80)
    assert grid.xy_to_pixel(np.array([-10.0, 10.0])).tolist() == [0, 0]
    assert grid.xy_to_pixel(np.array([-9.99, 9.99])).tolist() == [0, 0]
    assert grid.xy_to_pixel(np.array([-10.0, 9.74])).tolist() == [1, 0]
    assert grid.xy_to_pixel(np.array([-9.74, 10.0])).tolist() == [0, 1]
    assert grid.pixel_centre_xy(np.array([0, 0])).tolist() == [-9.875, 9.875]
    assert grid.window((0.0, 0.0), 20) == (30, 30)
