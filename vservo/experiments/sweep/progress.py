"""Progress of a running sweep on a terminal or in a log."""

from __future__ import annotations

import math
import time
from typing import Any, TextIO


class SweepProgress:
    """A progress bar over runs on a terminal, or a line every 5 % (and at the end)."""

    def __init__(self, total: int, done: int, stream: TextIO | None) -> None:
        self.total, self.done, self.stream = total, done, stream
        self.start = time.perf_counter()
        self.new = 0
        self.failed = 0
        self.tty = bool(stream and stream.isatty())
        self.next_mark = 0.0

    def update(self, record: dict[str, Any]) -> None:
        self.done += 1
        self.new += 1
        self.failed += record.get("status") == "failed"
        if self.stream is None:
            return
        frac = self.done / self.total if self.total else 1.0
        elapsed = time.perf_counter() - self.start
        rate = self.new / elapsed * 60 if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = left / (rate / 60) if rate > 0 else float("nan")
        text = (
            f"{self.done}/{self.total} runs ({100 * frac:3.0f} %), {self.failed} failed, "
            f"{rate:.1f} runs/min, ETA {eta:.0f} s"
        )
        if self.tty:
            filled = int(30 * frac)
            self.stream.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {text}")
            if self.done >= self.total:
                self.stream.write("\n")
        elif frac >= self.next_mark - 1e-9 or self.done >= self.total:
            self.stream.write(f"sweep: {text}\n")
            self.next_mark = math.floor(frac * 20 + 1e-9) / 20 + 0.05
        self.stream.flush()
