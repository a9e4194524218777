"""onnxruntime sessions for the bundle's graphs: created lazily, once per process and graph; thread-safe."""

from __future__ import annotations

import contextlib
import io
import os
import threading
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from toloc_edge.errors import BundleError, UserError

if TYPE_CHECKING:
    import numpy as np
    import onnxruntime as ort

# Measured on the 2-core build machines (docs/RUNTIME.md): at batch 1, one intra-op thread was faster and
# steadier than two for both graphs; batched evaluation may ask for more with --threads.
DEFAULT_THREADS = 1


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def make_options(threads: int, fixed_dims: Mapping[str, int] | None = None) -> ort.SessionOptions:
    """CPU session options (ORT_ENABLE_ALL) with `threads` intra-op threads that sleep, not spin, between runs,
    and the named symbolic dims fixed (`fixed_dims`), so the optimizer folds the shape arithmetic around them.

    Spinning pool threads would take a core from the Python stages between the two graphs on 2-core machines.
    onnxruntime is imported here, not at module level, so `--help` and `--version` answer without it.
    """
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    for dim_name, size in (fixed_dims or {}).items():
        opts.add_free_dimension_override_by_name(dim_name, size)
    return opts


def make_session(
    model_bytes: bytes,
    threads: int,
    name: str,
    fixed_dims: Mapping[str, int] | None = None,
    external: Mapping[str, np.ndarray] | None = None,
) -> ort.InferenceSession:
    """One CPU session of make_options(threads, fixed_dims) over `model_bytes`; a graph that does not load is a
    BundleError.

    `external` backs the graph's external initializers of those names with the caller's arrays (no copy; the
    session keeps them referenced, as onnxruntime needs them for its lifetime).
    """
    import onnxruntime as ort

    opts = make_options(threads, fixed_dims)
    values = {key: ort.OrtValue.ortvalue_from_numpy(array) for key, array in (external or {}).items()}
    if values:
        opts.add_external_initializers(list(values), list(values.values()))
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            session = ort.InferenceSession(model_bytes, sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:
        first = str(exc).strip().splitlines()[0][:160] if str(exc).strip() else type(exc).__name__
        if not _refuses_the_graph(exc):
            raise UserError(f"onnxruntime could not create a session for graph {name!r}: {first}") from exc
        raise BundleError(f"bundle graph {name!r} does not load in onnxruntime: {first}") from exc
    session.external_arrays = (values, external)
    return session


def _refuses_the_graph(exc: Exception) -> bool:
    """Whether a failure to create a session is the graph's (a bundle fault, exit 3): the session reads nothing but
    the graph's bytes and our options, so it is, unless this machine failed (memory, an allocation, the device or
    its execution provider), which the bundle is not blamed for."""
    from onnxruntime.capi import onnxruntime_pybind11_state as state

    device = tuple(getattr(state, n) for n in ("EPFail", "DeviceReset", "EngineError") if hasattr(state, n))
    machine_faults = (MemoryError, OSError, *device)
    return not isinstance(exc, machine_faults) and "allocat" not in str(exc).lower()


class LazySession:
    """A session built on first use from a bytes factory; later callers from any thread share it.

    `check`, if given, sees the new session before anyone uses it and may refuse it (BundleError);
    `fixed_dims` as in make_options; `external`, if given, makes the arrays of make_session's `external`.
    """

    def __init__(
        self,
        load_bytes: Callable[[], bytes],
        threads: int,
        name: str,
        check: Callable[[ort.InferenceSession], None] | None = None,
        fixed_dims: Mapping[str, int] | None = None,
        external: Callable[[], Mapping[str, np.ndarray]] | None = None,
    ) -> None:
        self._load_bytes = load_bytes
        self._external = external
        self._threads = threads
        self._check = check
        self._fixed_dims = dict(fixed_dims or {})
        self.name = name
        self._session: ort.InferenceSession | None = None
        self._lock = threading.Lock()

    def get(self) -> ort.InferenceSession:
        """The session, created on the first call (double-checked under a lock)."""
        session = self._session
        if session is None:
            with self._lock:
                if self._session is None:
                    arrays = None if self._external is None else self._external()
                    created = make_session(self._load_bytes(), self._threads, self.name, self._fixed_dims, arrays)
                    if self._check is not None:
                        self._check(created)
                    self._session = created
                session = self._session
        return session

    def close(self) -> None:
        """Drop the session (the next get() would create it again)."""
        with self._lock:
            self._session = None
