"""Long bundle fuzz (issue 4.2): each mutation in an isolated worker, watching for crashes, hangs and memory.

    python -m tools.fuzz_bundle --n 10000 [--seed 7] [--workers 2] [--out docs/results/fuzz_bundle.json]
    python -m tools.fuzz_bundle --mode manifest [--bundle PATH] [--out docs/results/fuzz_manifest.json]

A worker process generates mutation i from (seed, i), reports that it starts, then opens and verifies
it, then runs `bundle verify` and `localize` on it through the CLI (tools.manifest_edits.judge: they must
agree, without a traceback or exit 1). The parent counts a crash when the worker dies, a hang when it does
not answer within --timeout seconds (then kills and replaces it), and a memory fault when the traced peak of
opening and verifying exceeds twice the file size plus MEMORY_ALLOWANCE_BYTES (or on a MemoryError under the
worker's address-space cap). Counts are printed and saved as JSON. `--inject-faults` makes mutation 0 abort
its worker and mutation 1 sleep past the timeout, to show that the harness counts exactly one crash and one
hang.

`--mode manifest` edits every manifest field of the bundle (default: the fixture with a description grid) in
turn, re-sealed with valid checksums (tools.manifest_edits), and counts the edits where `bundle verify` and
`localize` disagree or either ends in a traceback or exit 1; --n caps the number of edits.
"""

from __future__ import annotations

import argparse
import collections
import json
import multiprocessing as mp
import os
import platform
import resource
import sys
import tempfile
import time
import tracemalloc
import warnings
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from tools.bundle_fixture import write_fixture_bundle
from tools.bundle_mutations import (
    LOADED,
    REFUSED,
    WARNED,
    base_bundle,
    mutation,
    payload_bytes,
    payloads_of,
    split_manifest,
    truncations,
    verify_mutated,
)
from tools.manifest_edits import FAULTS, OK, judge, manifest_edits, reseal

# The fuzz bundle is bigger than the test fixture so that the 2x memory bound is not lost in fixed overheads.
FUZZ_BUNDLE = {"num_tiles": 96, "dim": 32, "q": 4, "channels": 48, "features": "float16"}
# The manifest fuzz's bundle carries a description grid, so its keys are edited too.
MANIFEST_FUZZ_BUNDLE = {"grid_m": 5.0, "listing": "nearest-3"}
ADDRESS_SPACE_HEADROOM = 2 << 30
# Python objects of any refusal (manifest dict, exception, traceback) cost a few KiB whatever the file size.
MEMORY_ALLOWANCE_BYTES = 64 << 10


def _cap_address_space() -> None:
    pages = int(Path("/proc/self/statm").read_text().split()[0])
    limit = pages * resource.getpagesize() + ADDRESS_SPACE_HEADROOM
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def _judge(path: Path, original: dict[str, bytes], graph_changed: bool) -> tuple[str, int]:
    tracemalloc.start()
    try:
        status, bundle = verify_mutated(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    if bundle is not None:
        with bundle:
            if not graph_changed and payloads_of(bundle) != original:
                status = "lied"
    return status, peak


def _worker(conn: Connection, data: bytes, seed: int, workdir: str, inject: bool) -> None:
    """Serve mutation indices until told to stop; reply ("start", i), then (i, label, status, peak, ...)."""
    path = Path(workdir) / f"m{mp.current_process().pid}.tolb"
    base = Path(workdir) / f"base{mp.current_process().pid}.tolb"
    base.write_bytes(data)
    original = payload_bytes(base)
    cuts = truncations(data)
    _judge(base, original, False)
    judge(base, _manifest_or_empty(data))
    _cap_address_space()
    conn.send("ready")
    while (index := conn.recv()) is not None:
        rng = np.random.default_rng([seed, index])
        label, mutated = cuts[index] if index < len(cuts) else mutation(data, rng)
        path.write_bytes(mutated)
        conn.send(("start", index))
        if inject and index == 0:
            os.abort()
        if inject and index == 1:
            time.sleep(10.0)
        try:
            status, peak = _judge(path, original, label.startswith("graph"))
            verified, localized, fault = judge(path, _manifest_or_empty(mutated))
            if fault:
                status, detail = fault, f"verify {verified}, localize {localized}"
            else:
                detail = ""
        except MemoryError:
            status, peak, detail = "memory", 0, "MemoryError"
        except Exception as exc:
            status, peak, detail = "error", 0, f"{type(exc).__name__}: {str(exc)[:200]}"
        conn.send((index, label.split("@")[0], status, peak, len(mutated), detail))


def _manifest_or_empty(data: bytes) -> dict:
    """The mutated file's manifest if it still decodes as a map (to word the query in its templates), else {}."""
    try:
        manifest = split_manifest(data)[0]
    except Exception:
        return {}
    return manifest if isinstance(manifest, dict) else {}


class _Slot:
    """One worker process and the index it is running."""

    def __init__(self, ctx: mp.context.SpawnContext, data: bytes, seed: int, workdir: str, inject: bool) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker, args=(child, data, seed, workdir, inject), daemon=True)
        self.proc.start()
        if self.conn.recv() != "ready":
            raise RuntimeError("fuzz worker failed to start")
        self.index: int | None = None

    def kill(self) -> None:
        self.proc.kill()
        self.proc.join()


def run(n: int, seed: int, workers: int, timeout_s: float, inject: bool = False) -> dict:
    """Run n mutations (all truncations first) and return the counts and any faults found."""
    ctx = mp.get_context("spawn")
    with tempfile.TemporaryDirectory() as workdir:
        data = base_bundle(Path(workdir) / "seed.tolb", **FUZZ_BUNDLE)
        counts: collections.Counter[str] = collections.Counter()
        by_label: dict[str, collections.Counter[str]] = collections.defaultdict(collections.Counter)
        faults: list[dict] = []
        peak_ratio = 0.0
        slots = [_Slot(ctx, data, seed, workdir, inject) for _ in range(workers)]
        pending = list(range(n - 1, -1, -1))
        start = time.monotonic()
        while pending or any(s.index is not None for s in slots):
            for k, slot in enumerate(slots):
                if slot.index is None and pending:
                    slot.index = pending.pop()
                    slot.conn.send(slot.index)
                if slot.index is None:
                    continue
                result = _await(slot, timeout_s)
                if isinstance(result, str):
                    counts[result] += 1
                    slot.kill()
                    faults.append({"index": slot.index, "kind": result, "exitcode": slot.proc.exitcode})
                    slots[k] = _Slot(ctx, data, seed, workdir, inject)
                    continue
                _, label, status, peak, size, detail = result
                counts[status] += 1
                by_label[label][status] += 1
                if size >= MEMORY_ALLOWANCE_BYTES:
                    peak_ratio = max(peak_ratio, peak / size)
                if status in (LOADED, WARNED, REFUSED):
                    if peak > 2 * size + MEMORY_ALLOWANCE_BYTES:
                        counts["memory"] += 1
                        faults.append({"index": slot.index, "kind": "memory", "label": label, "peak": peak})
                else:
                    faults.append({"index": slot.index, "kind": status, "label": label, "detail": detail})
                slot.index = None
        for slot in slots:
            slot.conn.send(None)
            slot.proc.join(timeout=5)
    elapsed = time.monotonic() - start
    return {
        "n": n,
        "seed": seed,
        "injected_faults": inject,
        "workers": workers,
        "hang_timeout_s": timeout_s,
        "bundle_bytes": len(data),
        "fuzz_bundle": FUZZ_BUNDLE,
        "elapsed_s": round(elapsed, 1),
        "counts": dict(counts),
        "by_mutation": {k: dict(v) for k, v in sorted(by_label.items())},
        "max_traced_peak_over_file_size_files_over_64KiB": round(peak_ratio, 3),
        "memory_allowance_bytes": MEMORY_ALLOWANCE_BYTES,
        "faults": faults[:50],
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def _await(slot: _Slot, timeout_s: float) -> tuple | str:
    """The worker's result for its index, or "crash" / "hang"."""
    try:
        if not slot.conn.poll(30.0):
            return "hang"
        started = slot.conn.recv()
        if started != ("start", slot.index):
            return "crash"
        if not slot.conn.poll(timeout_s):
            return "hang"
        return slot.conn.recv()
    except (EOFError, ConnectionResetError, BrokenPipeError):
        return "crash"


def run_manifest(bundle: Path | None, n: int) -> dict:
    """Judge the first n manifest edits of `bundle` (None: the fixture with a description grid)."""
    with tempfile.TemporaryDirectory() as workdir:
        seed_path = Path(workdir) / "seed.tolb"
        if bundle is None:
            write_fixture_bundle(seed_path, **MANIFEST_FUZZ_BUNDLE)
        else:
            seed_path.write_bytes(bundle.read_bytes())
        data = seed_path.read_bytes()
        edits = manifest_edits(split_manifest(data)[0])[:n]
        counts: collections.Counter[str] = collections.Counter()
        faults: list[dict] = []
        start = time.monotonic()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for label, edited in edits:
                path = Path(workdir) / "edited.tolb"
                path.write_bytes(reseal(data, edited))
                verified, localized, fault = judge(path, edited)
                counts[fault or ("both_pass" if verified == OK else "both_refuse")] += 1
                if fault:
                    faults.append({"edit": label, "fault": fault, "verify": verified, "localize": localized})
    return {
        "mode": "manifest",
        "bundle": str(bundle) if bundle is not None else f"fixture {MANIFEST_FUZZ_BUNDLE}",
        "edits": len(edits),
        "elapsed_s": round(time.monotonic() - start, 1),
        "counts": dict(counts),
        "faults": faults[:50],
        "python": platform.python_version(),
        "machine": platform.machine(),
    }


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run, print and save the JSON; exit 1 when any fault was found."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=("mutate", "manifest"), default="mutate")
    parser.add_argument("--bundle", type=Path, default=None, help="manifest mode: bundle to edit [fixture]")
    parser.add_argument("--n", type=int, default=10000)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=1.0)
    parser.add_argument("--out", type=Path, default=None, help="[docs/results/fuzz_bundle.json or fuzz_manifest.json]")
    parser.add_argument("--inject-faults", action="store_true", help="Self-test: one crash, one hang.")
    args = parser.parse_args(argv)
    if args.mode == "manifest":
        report = run_manifest(args.bundle, args.n)
        kinds: tuple[str, ...] = FAULTS
    else:
        report = run(args.n, args.seed, args.workers, args.timeout, args.inject_faults)
        kinds = ("crash", "hang", "memory", "error", "lied", *FAULTS)
    text = json.dumps(report, indent=2, sort_keys=True)
    sys.stdout.write(text + "\n")
    out = args.out or Path(f"docs/results/fuzz_{'manifest' if args.mode == 'manifest' else 'bundle'}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text + "\n")
    faults = sum(report["counts"].get(k, 0) for k in kinds)
    return 1 if faults else 0


if __name__ == "__main__":
    sys.exit(main())
