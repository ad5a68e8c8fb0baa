"""What a run keeps: the output times, the signal buffers, and why a run stopped early.

Every run records through one :class:`Recorder` (the continuous run its evaluations at the
output times, the sampled run its held controller values), and ends inside one
:class:`RunStop`, which turns a controller's stop, Ctrl-C or a numerical failure into a
reason kept with the data recorded so far.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from vservo.errors import StopSimulation

__all__ = ["Progress", "Recorder", "RunStop", "record_times"]

Progress = Callable[[float, float], None]
"""``progress(t, duration)``, called after each recorded row (both in seconds)."""


class RunStop:
    """Context manager that ends a run early and keeps why: a controller's or the runner's
    :class:`~vservo.controllers.base.StopSimulation`, Ctrl-C (``"interrupted"``), or a
    numerical failure. Anything else (a programming error) propagates."""

    def __init__(self) -> None:
        self.reason: str | None = None

    def __enter__(self) -> RunStop:
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        if kind is None:
            return False
        if issubclass(kind, StopSimulation):
            self.reason = exc.reason
        elif issubclass(kind, KeyboardInterrupt):
            self.reason = "interrupted"
        elif issubclass(kind, ArithmeticError | np.linalg.LinAlgError):
            self.reason = f"numerical failure: {kind.__name__}: {exc}"
        else:
            return False
        return True


class Recorder:
    """Signals at the output times, one row per call, into buffers allocated at the first row
    (so memory is bounded by ``n_samples`` rows whatever the run does).

    ``buffers`` (name → array of ``n_samples`` rows, in recording order) are given instead by a
    writer that fills whole rows itself (:class:`~vservo.simulation.compiled.CompiledRecorder`):
    :meth:`add` then writes a row's named values into them and :meth:`signals` returns them
    contiguous.
    """

    def __init__(
        self,
        n_samples: int,
        duration: float,
        progress: Progress | None,
        buffers: dict[str, np.ndarray] | None = None,
    ) -> None:
        self.n_samples = n_samples
        self.duration = duration
        self.progress = progress
        self.buffers: dict[str, np.ndarray] = {} if buffers is None else buffers
        self.count = 0

    def add(self, t: float, row: dict[str, Any]) -> None:
        """Record ``row`` (name → value) at time ``t`` [s]; report progress."""
        buffers = self.buffers
        if not buffers:
            for name, value in row.items():
                arr = np.asarray(value, float)
                buffers[name] = np.full((self.n_samples, *arr.shape), np.nan)
        for name, value in row.items():
            buffers[name][self.count] = value
        self.count += 1
        if self.progress is not None:
            self.progress(t, self.duration)

    def signals(self) -> dict[str, np.ndarray]:
        """The rows recorded so far, by name (``{"t": []}`` when none)."""
        out = {name: np.ascontiguousarray(buf[: self.count]) for name, buf in self.buffers.items()}
        return out or {"t": np.zeros(0)}


def record_times(duration: float, record_dt: float) -> np.ndarray:
    """The output times ``k · record_dt`` up to ``duration`` [s] (both validated > 0)."""
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be > 0 s, got {duration}")
    if not (np.isfinite(record_dt) and record_dt > 0):
        raise ValueError(f"record_dt must be > 0 s, got {record_dt}")
    return np.arange(int(np.floor(duration / record_dt + 1e-9)) + 1) * record_dt
