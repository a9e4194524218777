"""`bundle build --workers N / --scheduler ADDRESS`: the bands as dask.distributed tasks write the one-process
bundle byte for byte, and a worker killed mid-build costs only its tasks."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("dask.distributed")

from dask.distributed import Client, LocalCluster

from export.bundle_build import build_town_bundle
from toloc_edge import Localizer

CROP = Path(__file__).resolve().parents[1] / "data" / "helsinki_crop.osm.pbf"
GRID_M = 4.0  # a coarser description grid than the default 2 m: a quarter of the cells, the same band logic

# The one-process build in a fresh interpreter, which must finish without importing dask.
ONE_PROCESS = """
import sys
from pathlib import Path
from export.bundle_build import build_town_bundle
build_town_bundle(Path(sys.argv[1]), Path(sys.argv[2]), rerank_grid_m=float(sys.argv[3]))
assert not any(name.split(".")[0] in ("dask", "distributed") for name in sys.modules), "one-process build imported dask"
"""


@pytest.fixture(scope="module")
def one_process(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    out = tmp_path_factory.mktemp("one") / "one.tolb"
    done = subprocess.run(
        [sys.executable, "-c", ONE_PROCESS, str(CROP), str(out), str(GRID_M)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr
    return out.read_bytes()


def test_two_local_workers_write_the_one_process_bundle(tmp_path: Path, one_process: bytes) -> None:
    lines: list[str] = []
    report = build_town_bundle(CROP, tmp_path / "two.tolb", rerank_grid_m=GRID_M, workers=2, announce=lines.append)
    assert report["bands"] >= 2 and report["distributed"]["worker_threads"] == 2
    assert any(line.startswith("distributed: ") and "GiB" in line for line in lines)
    assert (tmp_path / "two.tolb").read_bytes() == one_process
    assert sorted(p.name for p in tmp_path.iterdir()) == ["two.tolb"]
    # built with the shipped model, the bundle carries the shipped bundle's confidence fit and states it
    assert report["confidence"] == "the shipped bundle's fit"
    found = Localizer.open(tmp_path / "two.tolb").localize("The pose is on top of road. The pose is north of building.")
    assert found.confidence_10m is not None and 0.0 <= found.confidence_10m <= 1.0


def test_a_worker_killed_mid_build_costs_only_its_tasks(tmp_path: Path, one_process: bytes) -> None:
    quiet = {"dashboard_address": None, "silence_logs": logging.CRITICAL}
    with LocalCluster(n_workers=2, threads_per_worker=1, **quiet) as cluster, Client(cluster) as client:
        killed: list[int] = []

        def kill_a_busy_worker(stage: str, done: int, total: int) -> None:
            if stage != "bands" or done == 0 or killed:
                return
            busy = [address for address, keys in client.processing().items() if keys]
            if busy:
                pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)

        build_town_bundle(
            CROP, tmp_path / "killed.tolb", rerank_grid_m=GRID_M, scheduler=cluster.scheduler_address,
            progress=kill_a_busy_worker,
        )  # fmt: skip
        assert killed, "no worker was busy when the first band finished"
        assert killed[0] not in client.run(os.getpid).values()
    assert (tmp_path / "killed.tolb").read_bytes() == one_process


def test_a_local_clusters_workers_keep_the_allocator_and_threads_of_one_process() -> None:
    """dask's pre-spawn environment (glibc trimming freed memory above 64 KiB, one OpenMP thread) made each band
    of a worker 1.2-1.5x slower than in one process; a build's own local cluster starts its workers without it."""
    from export.bundle_dask import THREADS_ENV, BandCluster

    with BandCluster(1, None, lambda line: None) as cluster:
        seen = cluster.client.run(lambda: {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", THREADS_ENV)})
    (env,) = seen.values()
    assert env["MALLOC_TRIM_THRESHOLD_"] == os.environ.get("MALLOC_TRIM_THRESHOLD_")  # inherited, not dask's
    assert env[THREADS_ENV] == str(max(1, len(os.sched_getaffinity(0))))
