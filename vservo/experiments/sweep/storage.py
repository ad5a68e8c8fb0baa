"""A sweep's output folder on disk: run files, the index, and recovery after a crash.

Every file is written through :mod:`vservo.files` (whole or not at all, never through a link,
no link followed below the sweep's folder); ``index.jsonl`` gets one line per finished run,
appended without following a link (a line torn by a crash is ignored, run files not yet
indexed are indexed on resume, and the temporary files of a killed writer are removed).
Bookkeeping files are read only when they are regular files, up to a bound.
``--force`` removes only what a sweep writes (:data:`SWEEP_FILES`, :data:`SWEEP_FOLDERS`).
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
from pathlib import Path
from typing import Any, TextIO

from vservo.experiments.config import ConfigError
from vservo.experiments.sweep.spec import Sweep
from vservo.files import (
    LOCK_FILE,
    FileError,
    make_folder,
    open_append,
    open_regular,
    read_regular,
    remove_temporaries,
    write_atomic,
)
from vservo.simulation.results import _jsonable

INDEX_FIELDS = (
    "rms_exy_window",
    "rms_ea_window",
    "max_exy",
    "settling_time",
    "min_jacobian_ratio",
    "t_end",
    "wall_time",
    "cpu_time",
)


MAX_RECORD_FILE = 16 << 20
"""Largest run file or ``sweep.json`` read (16 MiB; a record takes a few kB)."""


def index_row(record: dict[str, Any]) -> dict[str, Any]:
    """The index line of a run record: identity, status and the key metrics."""
    m = record.get("metrics", {})
    row = {k: record.get(k) for k in ("run_id", "index", "variant", "seed", "status")}
    row["success"] = bool(m.get("success", False))
    row["message"] = record.get("message")
    row["params"] = record.get("params", {})
    for key in INDEX_FIELDS:
        row[key] = m.get(key)
    return row


def belongs(sweep: Sweep, row: dict[str, Any]) -> bool:
    """Whether an index row or run record is one of ``sweep``'s runs: run id ``%06d`` of its
    index below :meth:`~Sweep.n_runs`, of the variant at that index, with its parameters."""
    run_id, index = row.get("run_id"), row.get("index")
    if not (isinstance(run_id, str) and run_id.isdigit() and isinstance(index, int)):
        return False
    names = list(sweep.variants)
    return (
        run_id == f"{index:06d}"
        and 0 <= index < sweep.n_runs()
        and row.get("variant") == names[index % len(names)]
        and isinstance(row.get("params"), dict)
        and all(p.name in row["params"] for p in sweep.parameters)
    )


def read_index(path: Path, sweep: Sweep | None = None) -> dict[str, dict[str, Any]]:
    """Rows of ``index.jsonl`` by run id (only those of ``sweep``'s runs, when given).

    A line that is not a run's row — torn by a crash, not UTF-8, not JSON, JSON of another
    shape (``42``, ``{}``), or a row of another sweep — is ignored: that run counts as not done
    and is redone.
    """
    rows: dict[str, dict[str, Any]] = {}
    try:
        fh = open_regular(path)
    except FileNotFoundError:
        return rows
    with fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, RecursionError):
                continue
            if not (isinstance(row, dict) and isinstance(row.get("run_id"), str)):
                continue
            if "status" in row and (sweep is None or belongs(sweep, row)):
                rows[row["run_id"]] = row
    return rows


def _write_index_csv(rows: list[dict[str, Any]], path: Path) -> None:
    pnames: list[str] = []
    for r in rows:
        pnames += [p for p in r.get("params", {}) if p not in pnames]
    head = ["run_id", "variant", "seed", "status", "success", *pnames, *INDEX_FIELDS, "message"]
    text = io.StringIO(newline="")
    w = csv.writer(text)
    w.writerow(head)
    for r in rows:
        w.writerow(
            [r.get("run_id"), r.get("variant"), r.get("seed"), r.get("status"), r["success"]]
            + [r.get("params", {}).get(p) for p in pnames]
            + [r.get(k) for k in INDEX_FIELDS]
            + [r.get("message") or ""]
        )
    write_atomic(path, text.getvalue())


def _prepare_out(sweep: Sweep, out: Path, force: bool) -> None:
    meta_path = out / "sweep.json"
    h = sweep.config_hash()
    if os.path.lexists(meta_path):
        if force:
            _remove_sweep_files(out)  # what a sweep wrote, never a user's other files
        else:
            try:
                old = json.loads(read_regular(meta_path, MAX_RECORD_FILE)).get("config_hash")
            except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError):
                raise ConfigError(
                    f"{meta_path}: not a sweep description (corrupt); use --force to start over"
                ) from None
            if old != h:
                raise ConfigError(
                    f"{out}: holds a sweep of a different config (hash {old}, this one {h}); "
                    "use --force to start over or another --out"
                )
    elif out.exists() and any(p.name != LOCK_FILE for p in out.iterdir()):
        raise ConfigError(
            f"--out {out}: folder exists, is not empty and holds no sweep (sweep.json); "
            "choose another folder"
        )
    _make_folder(out, "runs")
    remove_temporaries(out)  # left by a killed writer (the lock is held)
    remove_temporaries(out / "runs")
    if not meta_path.is_file():
        meta = {
            "name": sweep.name,
            "source": sweep.source,
            "config_hash": h,
            "n_runs": sweep.n_runs(),
            "config": sweep.raw["sweep"],
        }
        write_atomic(meta_path, json.dumps(_jsonable(meta), indent=1) + "\n")


SWEEP_FILES = (
    "sweep.json",
    "index.jsonl",
    "index.csv",
    "summary.md",
    "summary.json",
    "success_region.png",
    "rms_exy_box.png",
    "rms_exy_hist.png",
)
SWEEP_FOLDERS = ("runs", "results")


def _make_folder(out: Path, name: str) -> Path:
    """``out/name`` created if needed; a link there is refused (ConfigError), not followed."""
    try:
        return make_folder(out / name, inside=out)
    except FileError as exc:
        raise ConfigError(f"--out {out}: {exc}") from None


def _remove_sweep_files(out: Path) -> None:
    """Delete what a sweep writes into ``out`` (``--force``); other files stay, and a link
    where a sweep keeps a folder is refused (ConfigError), neither followed nor removed."""
    for name in SWEEP_FOLDERS:
        if (out / name).is_symlink():
            raise ConfigError(
                f"--out {out}: {out / name} is a link, not a folder a sweep wrote; remove it "
                "or choose another --out"
            )
        if (out / name).is_dir():
            shutil.rmtree(out / name)
    for name in SWEEP_FILES:
        (out / name).unlink(missing_ok=True)


def _read_record(path: Path) -> dict[str, Any] | None:
    """A run file's record, or None when it is not one (torn, binary, edited...)."""
    try:
        record = json.loads(read_regular(path, MAX_RECORD_FILE))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None
    if not (isinstance(record, dict) and isinstance(record.get("run_id"), str)):
        return None
    return record if record["run_id"] == path.stem else None


def _recover(out: Path, sweep: Sweep, index: dict[str, dict[str, Any]], fh: TextIO) -> int:
    """Index run files written before a crash but not yet indexed (unreadable ones are
    deleted: their runs are redone; those of no run of ``sweep`` are left alone)."""
    n = 0
    for path in sorted((out / "runs").glob("*.json")):
        if path.stem not in index:
            record = _read_record(path)
            if record is None:
                path.unlink()
                continue
            if not belongs(sweep, record):
                continue
            row = index_row(record)
            index[row["run_id"]] = row
            fh.write(json.dumps(row) + "\n")
            n += 1
    fh.flush()
    return n


def _resume_index(out: Path, sweep: Sweep) -> dict[str, dict[str, Any]]:
    """The rows of ``sweep``'s runs in ``out/index.jsonl`` by run id, after repairing what a
    crash left: a line cut short is ended, and run files not yet indexed are indexed
    (:func:`_recover`)."""
    index_path = out / "index.jsonl"
    index = read_index(index_path, sweep)
    with open_append(index_path) as fh:
        size = os.fstat(fh.fileno()).st_size
        torn = size > 0 and os.pread(fh.fileno(), 1, size - 1) != b"\n"
        if torn:  # a line cut by a crash: end it so the next line starts clean
            fh.write("\n")
        _recover(out, sweep, index, fh)
    return index
