"""Per-stage progress on stderr: a bar on a terminal, a plain line every few seconds when piped or logged."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

import typer

PLAIN_EVERY_S = 5.0


class StageProgress:
    """Callable `(stage, done, total)`: one bar (or plain lines) per stage, closed when the next stage starts."""

    def __init__(self, stream: TextIO | None = None, plain_every_s: float = PLAIN_EVERY_S) -> None:
        self.stream = stream or sys.stderr
        self.plain = not self.stream.isatty()
        self.every_s = plain_every_s
        self.stage = ""
        self.bar: Any = None
        self.done = 0
        self.last_line_s = 0.0
        self.started_s = 0.0

    def __call__(self, stage: str, done: int, total: int) -> None:
        if stage != self.stage:
            self.close()
            self.stage, self.done, self.started_s = stage, 0, time.perf_counter()
            self.last_line_s = 0.0
            if not self.plain:
                self.bar = typer.progressbar(length=max(total, 1), label=f"{stage:<18}", file=self.stream)
                self.bar.__enter__()
        if self.bar is not None:
            self.bar.update(done - self.done)
        elif done == 0 or (total > 1 and (time.perf_counter() - self.last_line_s >= self.every_s or done >= total)):
            self.last_line_s = time.perf_counter()
            share = 100.0 * done / total if total else 100.0
            self.stream.write(f"{self.stage} ...\n" if done == 0 else f"{self.stage}: {done}/{total} ({share:.0f} %)\n")
            self.stream.flush()
        self.done = done

    def say(self, line: str) -> None:
        """A line of its own on the stream (the current stage's bar is closed first)."""
        self.close()
        self.stream.write(line + "\n")
        self.stream.flush()

    def close(self, finished: bool = True) -> None:
        """End the current stage's bar; plain mode says how long the stage took if it `finished`."""
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None
        elif self.stage and self.plain and finished:
            self.stream.write(f"{self.stage}: done in {time.perf_counter() - self.started_s:.1f} s\n")
            self.stream.flush()
        self.stage = ""
