"""Simulation results: named time series plus a summary, saved as ``.npz`` + ``summary.json``.

A :class:`Result` is what plots, benchmarks and replays read; they never touch the live loop.
Files in a result folder:

* ``result.npz`` — one array per signal (first axis = time), ``t`` included;
* ``summary.json`` — metrics, stop reason, integrator statistics, wall time, true parameters
  and the experiment config (when run from one).

Files are written to a unique temporary name and renamed, so a folder never holds a
half-written file. The same config on the same machine gives a bit-identical ``result.npz``
(the zip members carry no timestamps); ``summary.json`` differs in ``wall_time`` only.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

__all__ = ["Result"]

RESULT_FILE = "result.npz"
SUMMARY_FILE = "summary.json"


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray | np.generic):
        return _jsonable(value.tolist())
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _write_atomic(path: Path, write: Callable[[BinaryIO], Any]) -> None:
    """Write ``path`` through a fresh temporary file in its folder, then rename it.

    The temporary name is unique (``mkstemp``, created exclusively: a planted file or symlink
    is never followed) and the data reach the disk before the rename, so readers see the old
    file or the new one, never a mix; on any error the temporary file is removed.
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


class Result:
    """Named time series and a summary of one run.

    Parameters
    ----------
    signals : dict[str, np.ndarray]
        Each array has the time axis first; ``signals["t"]`` is the time [s].
    summary : dict
        JSON-serializable facts about the run (see :func:`vservo.metrics.summarize`).
    """

    def __init__(self, signals: dict[str, np.ndarray], summary: dict[str, Any]) -> None:
        if "t" not in signals:
            raise ValueError("a result needs a time signal 't'")
        self.signals = signals
        self.summary = summary

    @property
    def t(self) -> np.ndarray:
        return self.signals["t"]

    @property
    def stop_reason(self) -> str | None:
        """Why the run ended early, or ``None`` when it reached its final time."""
        return self.summary.get("stop_reason")

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(
                f"no signal {name!r}; available: {', '.join(sorted(self.signals))}"
            ) from None

    def __contains__(self, name: str) -> bool:
        return name in self.signals

    def save(self, folder: str | Path) -> Path:
        """Write ``result.npz`` and ``summary.json`` into ``folder`` (created if needed)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        text = json.dumps(_jsonable(self.summary), indent=2, allow_nan=False) + "\n"
        _write_atomic(folder / RESULT_FILE, lambda fh: np.savez(fh, **self.signals))
        _write_atomic(folder / SUMMARY_FILE, lambda fh: fh.write(text.encode()))
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> Result:
        """Read a result folder written by :meth:`save`."""
        folder = Path(folder)
        npz = folder / RESULT_FILE
        if not npz.is_file():
            raise FileNotFoundError(f"{folder}: no {RESULT_FILE} (not a vservo result folder)")
        with np.load(npz) as data:
            signals = {name: data[name] for name in data.files}
        summary_path = folder / SUMMARY_FILE
        summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
        return cls(signals, summary)

    def __repr__(self) -> str:
        end = float(self.t[-1]) if len(self.t) else 0.0
        return (
            f"Result({len(self.t)} samples to t = {end:g} s, signals: "
            f"{', '.join(sorted(self.signals))}; stop_reason = {self.stop_reason!r})"
        )
