"""onnxruntime sessions for the bundle's graphs: created lazily, once per process and graph; thread-safe."""

from __future__ import annotations

import os
import threading
from collections.abc import Callable

import onnxruntime as ort

from toloc_edge.bundle_graphs import open_session

# Measured on the 2-core build machines (docs/RUNTIME.md): at batch 1, one intra-op thread was faster and
# steadier than two for both graphs; batched evaluation may ask for more with --threads.
DEFAULT_THREADS = 1


def available_cores() -> int:
    """CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def make_session(model_bytes: bytes, threads: int, name: str) -> ort.InferenceSession:
    """One CPU session (onnxruntime's default ORT_ENABLE_ALL optimization) with `threads` intra-op threads."""
    return open_session(model_bytes, name, threads=threads)


class LazySession:
    """A session built on first use from a bytes factory; later callers from any thread share it."""

    def __init__(self, load_bytes: Callable[[], bytes], threads: int, name: str) -> None:
        self._load_bytes = load_bytes
        self._threads = threads
        self.name = name
        self._session: ort.InferenceSession | None = None
        self._lock = threading.Lock()

    def get(self) -> ort.InferenceSession:
        """The session, created on the first call (double-checked under a lock)."""
        session = self._session
        if session is None:
            with self._lock:
                if self._session is None:
                    self._session = make_session(self._load_bytes(), self._threads, self.name)
                session = self._session
        return session

    @property
    def loaded(self) -> bool:
        """Whether the session exists yet."""
        return self._session is not None
