"""`bundle build A.osm.pbf B.osm.pbf ... --out REGION/`: one shard per extract, and their region index.

Each extract is built as `bundle build` builds one (export.bundle_build: its own local frame, the same model and
options for all), into a temporary folder beside REGION; the index is written there by the region index's one
writer (toloc_edge.bundle.region.write_index), and the folder is renamed to REGION at the end, so a failed or
interrupted build leaves no partial region. What a user can get wrong (an --out that is a .tolb, a folder that is
not empty, a missing extract, two extracts that would make one shard id) is refused by `plan_region` before any
extract is read. Torch-free; the builds themselves need the [maps] extra.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from toloc_edge.bundle.region import write_index
from toloc_edge.errors import InputFileError, UsageError

INDEX_NAME = "region.json"
_EXTRACT_SUFFIXES = (".osm.pbf", ".osm.bz2", ".osm", ".pbf")

BuildOne = Callable[[Path, Path], dict[str, Any]]


@dataclass(frozen=True)
class RegionPlan:
    """A checked multi-extract build: the region folder to write and (shard id, extract) in build order."""

    out: Path
    shards: tuple[tuple[str, Path], ...]

    @property
    def index_path(self) -> Path:
        """The region index the build writes, inside the region folder."""
        return self.out / INDEX_NAME


def shard_id(extract: Path) -> str:
    """A shard's id (and file stem): the extract's name without its OSM suffix (helsinki.osm.pbf -> helsinki)."""
    name = extract.name
    for suffix in _EXTRACT_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return extract.stem


def plan_region(extracts: Sequence[Path], out: Path) -> RegionPlan:
    """Check a region build before any work: `out` a new or empty folder whose parent is writable, every extract
    a file, every shard id distinct. UsageError or InputFileError (one line) otherwise."""
    if out.suffix == ".tolb":
        raise UsageError(
            f"--out {out} names one bundle, but {len(extracts)} extracts make a region: name a folder "
            f"(e.g. --out {out.with_suffix('')})"
        )
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out} exists and is not a folder; name a new or empty folder for the region")
    if out.is_dir() and any(out.iterdir()):
        raise UsageError(f"--out {out} is a folder that is not empty; name a new or empty folder for the region")
    parent = out.absolute().parent
    if not parent.is_dir():
        raise UsageError(f"--out {out}: folder {parent} does not exist; create it first (mkdir -p {parent})")
    if not os.access(parent, os.W_OK):
        raise UsageError(f"--out {out}: folder {parent} is not writable")
    for extract in extracts:
        if not extract.is_file():
            raise InputFileError(f"extract {extract} does not exist (or is not a file); nothing was built")
    seen: dict[str, Path] = {}
    for extract in extracts:
        name = shard_id(extract)
        if name in seen:
            raise UsageError(f"extracts {seen[name]} and {extract} would both be shard {name!r}; rename one")
        seen[name] = extract
    return RegionPlan(out, tuple(seen.items()))


def build_region(plan: RegionPlan, build_one: BuildOne, announce: Callable[[str], None]) -> dict[str, Any]:
    """Build every shard with `build_one(extract, shard_path)` (one `bundle build` each), write the region index
    beside them, and move the folder to `plan.out`; returns the index path, each shard's build report and the
    total seconds."""
    t0 = time.perf_counter()
    parent = plan.out.absolute().parent
    work = Path(tempfile.mkdtemp(prefix=f".{plan.out.name}.", suffix=".part", dir=parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(work, 0o777 & ~umask)  # mkdtemp's folder is private; the region is an ordinary folder
        reports, paths = [], []
        for number, (name, extract) in enumerate(plan.shards, start=1):
            announce(f"shard {number}/{len(plan.shards)} {name!r}: {extract}")
            path = work / f"{name}.tolb"
            reports.append({"id": name, "extract": str(extract), **build_one(extract, path)})
            paths.append(path)
        doc = write_index(paths, work / INDEX_NAME)
        announce(f"region index: {len(doc['shards'])} shards, {sum(e['tiles'] for e in doc['shards'])} tiles")
        os.replace(work, plan.out)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    return {"index": str(plan.index_path), "shards": reports, "total_s": round(time.perf_counter() - t0, 2)}
