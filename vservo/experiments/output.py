"""Output folders that no two processes share and no name can escape.

``vservo run`` and ``vservo compare`` write into a folder they **claim** before any work:

* no ``--out``: ``runs/<name>-<YYYYmmdd-HHMMSS>`` is created with an exclusive ``mkdir``; if
  another process got that name in the same second, ``-2``, ``-3``... follow. ``<name>`` is
  :func:`safe_name` of the experiment's name (``../../x`` or ``/etc`` cannot leave ``runs/``).
* ``--out DIR``: the folder is created if needed and its lock file ``.vservo.lock`` is locked
  (``fcntl.flock``, :func:`vservo.files.holding_lock`); a second process finds it locked and
  stops with one line before running anything. The kernel drops the lock of a killed process,
  so its lock file is taken over, by one claimant only. A non-empty folder still needs
  ``--force``; the temporary files a killed writer left there (:func:`vservo.files.is_temporary`)
  are removed.

Claiming also proves the folder is writable (a read-only folder, ``--out`` under a file, a
missing permission), so such problems surface before the simulation, not after it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import time
from collections.abc import Iterator
from pathlib import Path

from vservo.experiments.config import ConfigError
from vservo.files import LOCK_FILE, FileError, LockHeld, holding_lock, remove_temporaries

__all__ = [
    "LOCK_FILE",
    "claim_folder",
    "lock_folder",
    "make_folder",
    "process_alive",
    "safe_name",
]


def safe_name(name: str, default: str = "run") -> str:
    """``name`` as one safe path component: letters, digits, ``.``, ``_``, ``-`` (≤ 80).

    Anything else becomes ``_``; leading dots are dropped (no ``.``, ``..`` or hidden names).
    """
    cleaned = re.sub(r"[^A-Za-z0-9._-]+", "_", str(name))
    cleaned = re.sub(r"^[._]+", "", cleaned)[:80].rstrip("_")
    return cleaned or default


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` exists (someone else's live process counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's live process
    return True


def make_folder(out: str | Path) -> Path:
    """``--out`` as a folder, created if needed (ConfigError when a file is in the way or it
    cannot be created)."""
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--out {folder}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        reason = "a parent is a file" if exc.errno == errno.ENOTDIR else exc.strerror
        raise ConfigError(f"--out {folder}: cannot create the folder: {reason}") from None
    return folder


@contextlib.contextmanager
def claim_folder(out: str | Path | None, name: str, force: bool = False) -> Iterator[Path]:
    """Claim an output folder for the duration of the ``with`` block (module docs).

    Raises
    ------
    ConfigError
        The folder is a file or cannot be created or written, another process holds it, or
        it is not empty and ``force`` is false.
    """
    if out is None:
        stem = Path("runs") / f"{safe_name(name)}-{time.strftime('%Y%m%d-%H%M%S')}"
        folder = None
        for k in range(1, 1000):
            candidate = stem if k == 1 else stem.with_name(f"{stem.name}-{k}")
            try:
                candidate.parent.mkdir(parents=True, exist_ok=True)
                candidate.mkdir()
            except FileExistsError:
                continue
            except OSError as exc:
                raise ConfigError(f"cannot create {candidate}: {exc.strerror}") from None
            folder = candidate
            break
        if folder is None:
            raise ConfigError(f"cannot find a free folder name next to {stem}")
    else:
        folder = make_folder(out)
    with lock_folder(folder):
        if not force and any(p.name != LOCK_FILE for p in folder.iterdir()):
            raise ConfigError(f"--out {folder}: folder exists and is not empty (use --force)")
        remove_temporaries(folder)  # a killed writer's (the lock is held)
        yield folder


@contextlib.contextmanager
def lock_folder(folder: Path) -> Iterator[Path]:
    """Hold ``folder``'s lock for the ``with`` block (module docs).

    Raises
    ------
    ConfigError
        Another live process holds it, or the lock file cannot be used (a link, FIFO or
        device planted there, a folder that cannot be written).
    """
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(holding_lock(folder))
        except LockHeld as exc:
            who = f"process {exc.pid}" if exc.pid else "another process"
            raise ConfigError(
                f"--out {folder}: {who} is writing into this folder ({exc.path} is locked)"
            ) from None
        except FileError as exc:
            raise ConfigError(f"--out {folder}: cannot write here: {exc}") from None
        yield folder
