"""A plain progress line on stderr every few seconds while a long verb runs, on a terminal or piped alike."""

from __future__ import annotations

import os
import sys
import threading
import time
from types import TracebackType
from typing import TextIO

EVERY_ENV = "TOLOC_PROGRESS_EVERY_S"
DEFAULT_EVERY_S = 5.0


class Heartbeat:
    """`with Heartbeat("export"):` writes "export: running, 12 s" every `every_s` seconds, then how long it took."""

    def __init__(self, verb: str, stream: TextIO | None = None, every_s: float | None = None) -> None:
        self.verb = verb
        self.stream = stream or sys.stderr
        self.every_s = every_s if every_s is not None else float(os.environ.get(EVERY_ENV, DEFAULT_EVERY_S))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name=f"heartbeat-{verb}", daemon=True)
        self._started_s = 0.0

    def _line(self, text: str) -> None:
        self.stream.write(f"{self.verb}: {text}\n")
        self.stream.flush()

    def _beat(self) -> None:
        while not self._stop.wait(self.every_s):
            self._line(f"running, {time.perf_counter() - self._started_s:.0f} s")

    def __enter__(self) -> Heartbeat:
        self._started_s = time.perf_counter()
        self._thread.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._stop.set()
        self._thread.join()
        if exc_type is None:
            self._line(f"done in {time.perf_counter() - self._started_s:.1f} s")
