"""Whether any query of a dataset stands inside a building: checked against the OSM building polygons with shapely,
not against the raster the queries were placed on, so a building the raster lacks is caught too.

    python -m maps.building_check runs/data/helsinki maps/data/helsinki.osm.pbf

prints one JSON object (per split: queries, how many stand inside a building polygon, the first ids) and exits 1
when any query does. The polygons are the extract's visible buildings as the reader types them, areas cut by the
extract boundary closed along it (maps.edge_areas); buildings the surface rules hide (underground) are not walls
one stands inside.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import shapely

from maps.dataset import load_dataset
from maps.osm_reader import OsmMap, read_osm
from maps.taxonomy import AREA, BUILDING_VALUE
from toloc_edge.errors import InputFileError

SHOWN_IDS = 20


def building_polygons(osm: OsmMap) -> list[shapely.Geometry]:
    """Every visible building of the extract as a shapely polygon (holes kept), in the extract's local frame."""
    out = []
    for element in osm.elements:
        if element.cls != "building":
            continue
        for p in element.polygons:
            if len(p.exterior) >= 3:
                shape = shapely.Polygon(p.exterior, [h for h in p.holes if len(h) >= 3])
                out.append(shape if shape.is_valid else shapely.make_valid(shape))
    return out


def inside_any(polygons: list[shapely.Geometry], points_xy: np.ndarray) -> np.ndarray:
    """bool per point: it lies in the interior of some polygon."""
    inside = np.zeros(len(points_xy), dtype=bool)
    if not polygons or not len(points_xy):
        return inside
    tree = shapely.STRtree(polygons)
    hits = tree.query(shapely.points(points_xy), predicate="within")
    inside[np.unique(hits[0])] = True
    return inside


def check_dataset(dataset_dir: Path, osm_path: Path) -> dict:
    """Per split of the dataset: how many queries stand inside a building polygon of the extract it was built from."""
    dataset = load_dataset(dataset_dir)
    osm = read_osm(osm_path)
    origin = (dataset.meta["origin_lat_deg"], dataset.meta["origin_lon_deg"])
    if origin != (osm.frame.origin_lat_deg, osm.frame.origin_lon_deg):
        raise InputFileError(f"{dataset_dir} was not built from {osm_path} (its local frame differs)")
    polygons = building_polygons(osm)
    report: dict = {
        "buildings": len(polygons),
        "building_pixels": int((dataset.raster[AREA] == BUILDING_VALUE).sum()),
        "splits": {},
    }
    for split in dataset.splits():
        queries = dataset.queries(split)
        inside = inside_any(polygons, np.array([q.position_xy for q in queries], dtype=np.float64).reshape(-1, 2))
        report["splits"][split] = {
            "queries": len(queries),
            "inside_building": int(inside.sum()),
            "query_ids": [queries[i].query_id for i in np.flatnonzero(inside)[:SHOWN_IDS]],
        }
    return report


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m maps.building_check", description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path, help="dataset folder (toloc-edge maps build)")
    parser.add_argument("osm_file", type=Path, help="the extract it was built from")
    args = parser.parse_args(argv)
    try:
        report = check_dataset(args.dataset, args.osm_file)
    except InputFileError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report, sort_keys=True))
    return int(any(s["inside_building"] for s in report["splits"].values()))


if __name__ == "__main__":
    sys.exit(main())
