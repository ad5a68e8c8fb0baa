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
import hashlib
import io
import json
import os
import tempfile
import zipfile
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


MAX_LOAD_BYTES = 2 << 30
"""Largest total size of the arrays :meth:`Result.load` accepts (2 GiB: what a run may record,
:data:`vservo.experiments.experiment.MAX_RECORD_BYTES`)."""


def _load_arrays(path: Path, data: bytes) -> dict[str, np.ndarray]:
    """The arrays of a ``result.npz``, refusing archives that are corrupt or too large."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            total = sum(info.file_size for info in archive.infolist())
            if total > MAX_LOAD_BYTES:
                raise ValueError(
                    f"{path}: its arrays would take {total / 2**30:.1f} GiB "
                    f"(more than {MAX_LOAD_BYTES >> 30} GiB): refused"
                )
        with np.load(io.BytesIO(data), allow_pickle=False) as arrays:
            signals = {name: arrays[name] for name in arrays.files}
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, KeyError) as exc:
        if isinstance(exc, ValueError) and "refused" in str(exc):
            raise
        raise ValueError(f"{path}: not a vservo result ({type(exc).__name__}: {exc})") from None
    if "t" not in signals:
        raise ValueError(f"{path}: not a vservo result (no time signal 't')")
    return signals


class Result:
    """Named time series and a summary of one run.

    Parameters
    ----------
    signals : dict[str, np.ndarray]
        Each array has the time axis first; ``signals["t"]`` is the time [s].
    summary : dict
        JSON-serializable facts about the run (see :func:`vservo.simulation.metrics.summarize`).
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

    def loop_signals(self, loop: str) -> dict[str, np.ndarray]:
        """The signals a loop recorded (``"kinematic"`` or ``"dynamic"``): its state blocks and
        diagnostics, by name (``summary["signal_sources"]``; the runner's own signals —
        ``q``, ``tau``, the features, ``u`` … — belong to neither)."""
        sources = self.summary.get("signal_sources") or {}
        if loop not in ("kinematic", "dynamic"):
            raise ValueError(f"loop must be 'kinematic' or 'dynamic', got {loop!r}")
        return {name: self.signals[name] for name in sources.get(loop, ()) if name in self.signals}

    def save(self, folder: str | Path) -> Path:
        """Write ``result.npz``, then ``summary.json`` into ``folder`` (created if needed).

        The summary records the SHA-256 of the ``result.npz`` it belongs to
        (``result_sha256``), so :meth:`load` can refuse a pair mixed from two runs (a summary
        replaced while its result was not, e.g. on a full disk).
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        buffer = io.BytesIO()
        np.savez(buffer, **self.signals)
        data = buffer.getvalue()
        summary = dict(self.summary, result_sha256=hashlib.sha256(data).hexdigest())
        text = json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n"
        _write_atomic(folder / RESULT_FILE, lambda fh: fh.write(data))
        _write_atomic(folder / SUMMARY_FILE, lambda fh: fh.write(text.encode()))
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> Result:
        """Read a result folder written by :meth:`save`.

        Raises
        ------
        FileNotFoundError
            No ``result.npz`` in ``folder``.
        ValueError
            A file that is not a vservo result (corrupt, or its arrays would take more than
            :data:`MAX_LOAD_BYTES` to load), or a ``summary.json`` of another ``result.npz``.
        """
        folder = Path(folder)
        npz = folder / RESULT_FILE
        if not npz.is_file():
            raise FileNotFoundError(f"{folder}: no {RESULT_FILE} (not a vservo result folder)")
        data = npz.read_bytes()
        summary_path = folder / SUMMARY_FILE
        summary: dict[str, Any] = {}
        if summary_path.is_file():
            try:
                summary = json.loads(summary_path.read_text(encoding="utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ValueError(f"{summary_path}: not a vservo summary ({exc})") from None
            if not isinstance(summary, dict):
                raise ValueError(f"{summary_path}: not a vservo summary (not a mapping)")
            expected = summary.pop("result_sha256", None)  # a fact of the files, not the run
            if expected is not None and expected != hashlib.sha256(data).hexdigest():
                raise ValueError(
                    f"{folder}: {SUMMARY_FILE} belongs to another {RESULT_FILE} (checksum "
                    "differs): the folder mixes two runs"
                )
        return cls(_load_arrays(npz, data), summary)

    def __repr__(self) -> str:
        end = float(self.t[-1]) if len(self.t) else 0.0
        return (
            f"Result({len(self.t)} samples to t = {end:g} s, signals: "
            f"{', '.join(sorted(self.signals))}; stop_reason = {self.stop_reason!r})"
        )
