"""The shipped OSM extracts are the files PROVENANCE.md names, byte for byte."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

DATA = Path(__file__).resolve().parents[2] / "maps" / "data"


def test_shipped_extracts_match_their_provenance_checksums() -> None:
    text = (DATA / "PROVENANCE.md").read_text()
    rows = re.findall(r"^\| `([\w.]+\.osm\.pbf)` \|.*\| `([0-9a-f]{64})` \| (\d+) \|$", text, re.MULTILINE)
    assert {name for name, _, _ in rows} == {"helsinki.osm.pbf", "monaco.osm.pbf", "kotka.osm.pbf", "boras.osm.pbf"}
    for name, sha, size in rows:
        blob = (DATA / name).read_bytes()
        assert len(blob) == int(size)
        assert hashlib.sha256(blob).hexdigest() == sha
