"""Progress display on stderr: a live line on a terminal, nothing when piped (per-task lines
are printed by the callers either way)."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressLine:
    """``label: 450/9000 s (5%)`` redrawn in place; silent unless the stream is a terminal."""

    MIN_INTERVAL_S = 0.2
    """Shortest time between two redraws."""

    def __init__(self, label: str, unit: str = "s", stream: TextIO | None = None) -> None:
        self.label = label
        self.unit = unit
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty()
        self._last = 0.0

    def __call__(self, done: float, total: float) -> None:
        now = time.monotonic()
        if not self.enabled or now - self._last < self.MIN_INTERVAL_S:
            return
        self._last = now
        pct = 100.0 * done / total if total else 100.0
        self.stream.write(f"\r{self.label}: {done:.0f}/{total:.0f} {self.unit} ({pct:.0f}%)\x1b[K")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\r\x1b[K")
            self.stream.flush()


def note(message: str) -> None:
    """One line of progress on stderr (kept out of stdout so --json stays parseable)."""
    print(message, file=sys.stderr, flush=True)
