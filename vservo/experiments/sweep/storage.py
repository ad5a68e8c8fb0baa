"""A sweep's output folder on disk: run files, the index, and recovery after a crash.

Run files are written atomically; ``index.jsonl`` gets one line per finished run (a line
torn by a crash is ignored, and run files not yet indexed are indexed on resume).
``--force`` removes only what a sweep writes (:data:`SWEEP_FILES`, :data:`SWEEP_FOLDERS`).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path
from typing import Any

from vservo.experiments.config import ConfigError
from vservo.experiments.output import LOCK_FILE
from vservo.experiments.sweep.spec import Sweep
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


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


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


def read_index(path: Path) -> dict[str, dict[str, Any]]:
    """Rows of ``index.jsonl`` by run id.

    A line that is not a run's row — torn by a crash, not UTF-8, not JSON, or JSON of another
    shape (``42``, ``{}``) — is ignored: that run counts as not done and is redone.
    """
    rows: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        return rows
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                row = json.loads(line)
            except (json.JSONDecodeError, RecursionError):
                continue
            if isinstance(row, dict) and isinstance(row.get("run_id"), str) and "status" in row:
                rows[row["run_id"]] = row
    return rows


def _write_index_csv(rows: list[dict[str, Any]], path: Path) -> None:
    pnames: list[str] = []
    for r in rows:
        pnames += [p for p in r.get("params", {}) if p not in pnames]
    head = ["run_id", "variant", "seed", "status", "success", *pnames, *INDEX_FIELDS, "message"]
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for r in rows:
            w.writerow(
                [r.get("run_id"), r.get("variant"), r.get("seed"), r.get("status"), r["success"]]
                + [r.get("params", {}).get(p) for p in pnames]
                + [r.get(k) for k in INDEX_FIELDS]
                + [r.get("message") or ""]
            )
    os.replace(tmp, path)


def _prepare_out(sweep: Sweep, out: Path, force: bool) -> None:
    meta_path = out / "sweep.json"
    h = sweep.config_hash()
    if meta_path.is_file():
        try:
            old = json.loads(meta_path.read_text(encoding="utf-8")).get("config_hash")
        except (UnicodeDecodeError, json.JSONDecodeError, AttributeError):
            raise ConfigError(
                f"{meta_path}: not a sweep description (corrupt); use --force to start over"
            ) from None
        if force:
            _remove_sweep_files(out)  # what a sweep wrote, never a user's other files
        elif old != h:
            raise ConfigError(
                f"{out}: holds a sweep of a different config (hash {old}, this one {h}); "
                "use --force to start over or another --out"
            )
    elif out.exists() and any(p.name != LOCK_FILE for p in out.iterdir()):
        raise ConfigError(
            f"--out {out}: folder exists, is not empty and holds no sweep (sweep.json); "
            "choose another folder"
        )
    (out / "runs").mkdir(parents=True, exist_ok=True)
    if not meta_path.is_file():
        meta = {
            "name": sweep.name,
            "source": sweep.source,
            "config_hash": h,
            "n_runs": sweep.n_runs(),
            "config": sweep.raw["sweep"],
        }
        _atomic_write(meta_path, json.dumps(_jsonable(meta), indent=1) + "\n")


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


def _remove_sweep_files(out: Path) -> None:
    """Delete what a sweep writes into ``out`` (``--force``); other files stay."""
    for name in SWEEP_FOLDERS:
        if (out / name).is_dir():
            shutil.rmtree(out / name)
    for name in SWEEP_FILES:
        (out / name).unlink(missing_ok=True)


def _read_record(path: Path) -> dict[str, Any] | None:
    """A run file's record, or None when it is not one (torn, binary, edited...)."""
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return None
    if not (isinstance(record, dict) and isinstance(record.get("run_id"), str)):
        return None
    return record if record["run_id"] == path.stem else None


def _recover(out: Path, index: dict[str, dict[str, Any]], fh) -> int:
    """Index run files written before a crash but not yet indexed (unreadable ones are
    deleted: their runs are redone)."""
    n = 0
    for path in sorted((out / "runs").glob("*.json")):
        if path.stem not in index:
            record = _read_record(path)
            if record is None:
                path.unlink()
                continue
            row = index_row(record)
            index[row["run_id"]] = row
            fh.write(json.dumps(row) + "\n")
            n += 1
    fh.flush()
    return n


def _resume_index(out: Path) -> dict[str, dict[str, Any]]:
    """The rows of ``out/index.jsonl`` by run id, after repairing what a crash left: a line
    cut short is ended, and run files not yet indexed are indexed (:func:`_recover`)."""
    index_path = out / "index.jsonl"
    index = read_index(index_path)
    torn = index_path.is_file() and index_path.stat().st_size > 0
    if torn:
        with open(index_path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            torn = fh.read(1) != b"\n"
    with open(index_path, "a") as fh:
        if torn:  # a line cut by a crash: end it so the next line starts clean
            fh.write("\n")
        _recover(out, index, fh)
    return index
