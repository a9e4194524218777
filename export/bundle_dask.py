"""`bundle build --workers N | --scheduler ADDRESS`: the build's bands as tasks on dask.distributed.

Each band (export.bundle_build.build_band) is one task. What every band reads (elements, plan, map tower graph)
goes to each worker once; each worker keeps one map-tower session, and a local cluster's workers split the cores
between them (the map tower and the ray walk each on cores // N threads), since the tasks are the parallelism.
The client takes each band's part as soon as it finishes, so a worker lost mid-build costs only the tasks it was
running: the scheduler runs them again on another worker. The parts merge in band order as the one-process build
merges them, so the bundle is byte for byte the same, and the writer puts it under a temporary name that is
renamed only once the bundle has been checked (export.bundle_writer): never a partial bundle.
Before anything is submitted, each task's memory is estimated from its band (the cost model of
export.bundle_plan), and a task that would not fit a worker's memory limit is refused.
No other module imports dask (the [scale] extra); the one-process build never loads this one.
"""

from __future__ import annotations

import hashlib
import logging
import os
from collections.abc import Callable, Iterator
from types import TracebackType
from typing import Any

import dask
from dask.distributed import Client, LocalCluster, as_completed
from distributed.scheduler import KilledWorker

from export.bundle_build import BandInputs, BandPart, Progress, band_tiles, build_band
from export.bundle_plan import CELL_BYTES, FIXED_BYTES, PEAK_BYTES_PER_PX, Plan
from export.package_reader import MAP_TOWER_GRAPH
from toloc_edge.errors import InputFileError, UserError
from toloc_edge.sessions import available_cores, make_session

# A band task is a pure function of its inputs, so one that fails (a worker dying mid-task can leave its
# replacement's first run failing inside dask's own event loop) is simply run again, up to this many times
TASK_RETRIES = 2
# A band whose future is lost with a worker (cancelled as "already forgotten", its worker killed, its result
# unreadable) is submitted again, with its inputs scattered again, up to this many times; one whose own code
# raised is not.
RESUBMITS = 3

# Bands per worker a distributed build aims for, so that the last tasks do not leave workers idle for long; a
# band's Y margins are drawn by both bands beside it, so more bands cost more work in all.
TASKS_PER_WORKER = 2
# The band budget is halved towards this floor until there are that many bands.
MIN_TASK_BUDGET_BYTES = 16 * 1024 * 1024
# Seconds to wait for a scheduler named by --scheduler.
CONNECT_TIMEOUT_S = 30

# Threads a worker's band may use (map tower and ray walk), set by a local cluster for its workers; a worker
# without it (a cluster started elsewhere) uses one.
THREADS_ENV = "TOLOC_BAND_THREADS"

# One map-tower session per worker process, by graph digest.
_SESSIONS: dict[bytes, Any] = {}


def _band_task(inputs: BandInputs, index: int) -> BandPart:
    """One band on a worker, with the worker's own map-tower session, on its share of the cores."""
    import numba

    threads = max(1, int(os.environ.get(THREADS_ENV, "1")))
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    digest = hashlib.sha256(inputs.graph).digest()
    if digest not in _SESSIONS:
        _SESSIONS[digest] = make_session(inputs.graph, threads, MAP_TOWER_GRAPH)
    return build_band(inputs, index, _SESSIONS[digest])


def task_bytes(plan: Plan, index: int, tile_bytes: int, grid_m: float) -> int:
    """Estimated peak memory of band `index`'s task: its raster at the cost model's bytes per pixel, its tiles'
    arrays, its description cells, and a worker's fixed share."""
    band = plan.bands[index]
    pixels = band.grid.rows * band.grid.cols
    cells = int(pixels / band.grid.px_per_m**2 / grid_m**2) if grid_m > 0 else 0
    return int(pixels * PEAK_BYTES_PER_PX + band_tiles(plan, index) * tile_bytes + cells * CELL_BYTES + FIXED_BYTES)


class BandCluster:
    """A dask.distributed client for one build: a LocalCluster of `workers` processes, or the running cluster at
    `scheduler`; closed (the local cluster shut down) at the end of the `with` block."""

    def __init__(self, workers: int | None, scheduler: str | None, announce: Callable[[str], None]) -> None:
        self.announce = announce
        self._cluster: LocalCluster | None = None
        try:
            if scheduler is not None:
                self.client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            else:
                count = workers or 1
                # dask starts workers with MALLOC_TRIM_THRESHOLD_=65536 and one OpenMP thread: the band's numpy
                # temporaries then go back to the OS and fault in again (5-9 s of system time in 40 s of bands on
                # Monaco). A local cluster's workers start without that environment (THREADS_ENV sets the threads)
                with dask.config.set({"distributed.nanny.pre-spawn-environ": {}}):
                    self._cluster = LocalCluster(
                        n_workers=count,
                        threads_per_worker=1,
                        processes=True,
                        dashboard_address=None,
                        silence_logs=logging.ERROR,
                        env={THREADS_ENV: str(max(1, available_cores() // count))},
                    )
                self.client = Client(self._cluster)
        except OSError as exc:
            self.close()
            raise UserError(f"cannot reach the dask scheduler {scheduler or '(local)'}: {exc}") from None
        info = self.client.scheduler_info()
        self.address = str(info.get("address", scheduler))
        self.threads = sum(int(w.get("nthreads", 1)) for w in info["workers"].values()) or 1
        limits = [int(w.get("memory_limit") or 0) for w in info["workers"].values()]
        self.memory_limit = min((m for m in limits if m > 0), default=0)

    @property
    def local(self) -> bool:
        """Whether this build started the cluster (a LocalCluster) rather than joined a running one."""
        return self._cluster is not None

    def plan(self, replan: Callable[[int], Plan], budget_bytes: int) -> Plan:
        """The build's plan with its band budget halved until every worker thread has TASKS_PER_WORKER bands (or
        the budget reaches MIN_TASK_BUDGET_BYTES): a map in one band leaves all but one worker idle."""
        plan = replan(budget_bytes)
        while len(plan.bands) < TASKS_PER_WORKER * self.threads and budget_bytes > MIN_TASK_BUDGET_BYTES:
            budget_bytes = max(budget_bytes // 2, MIN_TASK_BUDGET_BYTES)
            plan = replan(budget_bytes)
        return plan

    def run(self, inputs: BandInputs, tile_bytes: int, progress: Progress) -> Iterator[BandPart]:
        """Every band's part, in the order they finish (merge_bands orders them), progress on the way; a band
        lost with a worker is submitted again (RESUBMITS), one whose own code raised ends the build (UserError)."""
        plan = inputs.plan
        grid_m = 0.0 if inputs.merger is None else inputs.merger.grid_m
        estimates = [task_bytes(plan, i, tile_bytes, grid_m) for i in range(len(plan.bands))]
        largest = max(estimates, default=0)
        if self.memory_limit and largest > self.memory_limit:
            raise InputFileError(
                f"a band task needs about {largest / 2**30:.1f} GiB, more than a worker's limit of "
                f"{self.memory_limit / 2**30:.1f} GiB: give the workers more memory or build with fewer of them"
            )
        limit = f"{self.memory_limit / 2**30:.1f} GiB" if self.memory_limit else "none"
        self.announce(
            f"distributed: {len(estimates)} band tasks on {self.threads} worker threads ({self.address}); "
            f"memory per task about {min(estimates, default=0) / 2**30:.2f}-{largest / 2**30:.2f} GiB "
            f"(worker limit {limit})"
        )
        shared = [self.client.scatter(inputs, broadcast=True)]
        band_of: dict[Any, int] = {}  # by future key

        def submit(index: int) -> Any:
            future = self.client.submit(_band_task, shared[0], index, pure=False, retries=TASK_RETRIES)
            band_of[future.key] = index
            return future

        pending = as_completed([submit(i) for i in range(len(plan.bands))])
        resubmitted = [0] * len(plan.bands)
        total, done = int(plan.candidates.sum()), 0
        progress("bands", 0, total)
        for future in pending:
            index = band_of.pop(future.key)
            try:
                part: BandPart = future.result()
            except UserError:
                raise
            except Exception as exc:
                first = (str(exc).splitlines() or [""])[0]
                lost = future.status != "error" or isinstance(exc, KilledWorker)
                if not lost or resubmitted[index] >= RESUBMITS:
                    raise UserError(f"a band task failed on the dask cluster: {type(exc).__name__}: {first}") from None
                resubmitted[index] += 1
                self.announce(f"distributed: band {index} lost with a worker ({type(exc).__name__}); submitted again")
                shared[0] = self.client.scatter(inputs, broadcast=True)  # its inputs may have gone with the worker
                pending.add(submit(index))
                continue
            future.release()
            done += band_tiles(plan, part.index)
            progress("bands", done, total)
            yield part

    def close(self) -> None:
        """Close the client and shut the local cluster down (a remote cluster keeps running)."""
        client = getattr(self, "client", None)
        if client is not None:
            client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> BandCluster:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
