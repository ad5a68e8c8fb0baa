"""Simulation results: named time series plus a summary, saved as ``.npz`` + ``summary.json``.

A :class:`Result` is what plots, benchmarks and replays read; they never touch the live loop.
Files in a result folder:

* ``result.npz`` — one array per signal (first axis = time), ``t`` included;
* ``summary.json`` — metrics, stop reason, integrator statistics, wall time, true parameters
  and the experiment config (when run from one).

Both files are written whole to unpredictable temporary names before either is renamed into
place (:func:`vservo.files.write_together`), so a folder never holds a half-written file and a
full disk keeps the previous pair. The same config on the same machine gives a bit-identical
``result.npz`` (the zip members carry no timestamps); ``summary.json`` differs in
``wall_time`` only.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from vservo.files import make_folder, read_regular, write_together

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


MAX_LOAD_BYTES = 2 << 30
"""Largest total size of the arrays :meth:`Result.load` accepts (2 GiB: what a run may record,
:data:`vservo.experiments.experiment.MAX_RECORD_BYTES`)."""


MAX_SUMMARY_BYTES = 64 << 20
"""Largest ``summary.json`` :meth:`Result.load` reads (64 MiB; a run's summary takes kB)."""


def _read(path: Path, limit: int) -> bytes:
    """A regular file's bytes up to ``limit`` (a FIFO, device or bigger file: ValueError)."""
    try:
        return read_regular(path, limit, follow=True)  # a folder the user named
    except OSError as exc:
        raise ValueError(f"{path}: not a vservo result file ({exc})") from None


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

    def save(self, folder: str | Path, *, inside: str | Path | None = None) -> Path:
        """Write ``result.npz`` and ``summary.json`` into ``folder`` (created if needed).

        The summary records the SHA-256 of the ``result.npz`` it belongs to
        (``result_sha256``), so :meth:`load` can refuse a pair mixed from two runs. Both files
        are whole on the disk before either replaces its predecessor: a full disk or a file
        size limit leaves the previous pair as it was (:func:`vservo.files.write_together`).

        Parameters
        ----------
        inside : path-like, optional
            A folder above ``folder`` (an output folder others may write): no link between it
            and ``folder`` is followed.

        Raises
        ------
        vservo.files.FileError
            The pair could not be written (one line: which file, why, what was kept).
        """
        folder = make_folder(folder, inside)
        buffer = io.BytesIO()
        np.savez(buffer, **self.signals)
        data = buffer.getvalue()
        summary = dict(self.summary, result_sha256=hashlib.sha256(data).hexdigest())
        text = json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n"
        write_together([(folder / RESULT_FILE, data), (folder / SUMMARY_FILE, text)], inside=inside)
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> Result:
        """Read a result folder written by :meth:`save`.

        The archive is checked first (a torn or corrupt file is reported as such), then the
        summary must carry the checksum of that archive.

        Raises
        ------
        FileNotFoundError
            No ``result.npz`` in ``folder``.
        ValueError
            A file that is not a vservo result (corrupt, not a regular file, or its arrays
            would take more than :data:`MAX_LOAD_BYTES` to load), or a ``summary.json`` that is
            not the one of this ``result.npz`` (another checksum, or none).
        """
        folder = Path(folder)
        npz = folder / RESULT_FILE
        if not npz.is_file():
            raise FileNotFoundError(f"{folder}: no {RESULT_FILE} (not a vservo result folder)")
        data = _read(npz, MAX_LOAD_BYTES + (64 << 20))  # the arrays and the archive's frame
        signals = _load_arrays(npz, data)
        summary_path = folder / SUMMARY_FILE
        summary: dict[str, Any] = {}
        if os.path.lexists(summary_path):  # a folder or FIFO there is refused, not skipped
            try:
                summary = json.loads(_read(summary_path, MAX_SUMMARY_BYTES).decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ValueError(f"{summary_path}: not a vservo summary ({exc})") from None
            if not isinstance(summary, dict):
                raise ValueError(f"{summary_path}: not a vservo summary (not a mapping)")
            expected = summary.pop("result_sha256", None)  # a fact of the files, not the run
            if expected is None:
                raise ValueError(
                    f"{summary_path}: no result_sha256: not written with this {RESULT_FILE} "
                    "(every summary vservo writes names its result's checksum)"
                )
            if expected != hashlib.sha256(data).hexdigest():
                raise ValueError(
                    f"{folder}: {SUMMARY_FILE} belongs to another {RESULT_FILE} (checksum "
                    "differs): the folder mixes two runs"
                )
        return cls(signals, summary)

    def __repr__(self) -> str:
        end = float(self.t[-1]) if len(self.t) else 0.0
        return (
            f"Result({len(self.t)} samples to t = {end:g} s, signals: "
            f"{', '.join(sorted(self.signals))}; stop_reason = {self.stop_reason!r})"
        )
