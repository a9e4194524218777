"""A sparse extract for measuring `bundle build`: the Helsinki test crop plus one tree about 4 km north-east.

    python -m tools.make_sparse_extract runs/sparse.osm.pbf

Its box grows from 0.16 to 19 km2 (306 Mpx of raster at 4 px/m) while what is mapped stays about 0.3 km2:
a build whose cost followed the box would need some 11 GB.
"""

from __future__ import annotations

import sys
from pathlib import Path

import osmium

CROP = Path(__file__).resolve().parents[1] / "tests" / "data" / "helsinki_crop.osm.pbf"
OFFSET_DEG = (0.036, 0.072)  # (lat, lon): about 4.0 km north, 4.0 km east at 60.17 N


def write_sparse(out: Path) -> None:
    """Copy the crop's objects, then add the far tree (the file is then unsorted: the reader sorts it)."""
    out.unlink(missing_ok=True)
    writer = osmium.SimpleWriter(str(out))
    first, last_id = None, 0
    for obj in osmium.FileProcessor(str(CROP)):
        if obj.is_node():
            writer.add_node(obj)
            last_id = max(last_id, obj.id)
            if first is None and obj.location.valid():
                first = (obj.location.lat, obj.location.lon)
        elif obj.is_way():
            writer.add_way(obj)
        elif obj.is_relation():
            writer.add_relation(obj)
    if first is None:
        raise SystemExit(f"{CROP} holds no located node")
    location = (first[1] + OFFSET_DEG[1], first[0] + OFFSET_DEG[0])
    writer.add_node(osmium.osm.mutable.Node(id=last_id + 1, location=location, tags={"natural": "tree"}))
    writer.close()


if __name__ == "__main__":
    write_sparse(Path(sys.argv[1]))
