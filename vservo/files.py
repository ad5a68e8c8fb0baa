"""Every file vservo writes, and the lock of an output folder: one writer, one lock.

The bottom layer: this module imports nothing from the rest of vservo, so the model,
simulation, experiments, reports and viz packages all write through it.

Writing (:func:`write_atomic`, :func:`write_together`)
    The data go to a fresh temporary file in the target's folder, ``.<name>.<16 random hex
    digits>.tmp`` (unpredictable: no one can plant a file or link there in advance), created
    with ``O_CREAT | O_EXCL | O_NOFOLLOW`` so nothing already at that name is ever opened; they
    are written, flushed to the disk (``fsync``) and the file is renamed over the target. A
    rename replaces a link at the target by the new file, it never writes through the link.
    Readers see the old file or the new one, never a mix. On any error (a full disk, a file
    size limit, a signal) the temporary files are removed and every target is left as it was;
    the error is a :class:`FileError` whose message is one line naming the file.
    :func:`write_together` writes several files whole before it renames any (a result and its
    summary).

Folders (``inside=``)
    A writer follows links in the folder it is given (a user may keep results on a linked
    disk), except below ``inside``: each folder between ``inside`` and the file is opened with
    ``O_NOFOLLOW``, so a link planted at ``runs/`` of a shared output folder is refused, not
    followed. The folder is opened once and the temporary file and the rename both go through
    that descriptor: the file cannot land in a folder swapped in meanwhile.

Modes
    Files are created with mode ``0o666`` less the process umask (``0644`` under the usual
    umask ``022``), like any file a program creates: every output of a run has the same mode,
    and the owner's umask decides who may read results (``umask 077`` keeps them private).

Reading (:func:`read_regular`, :func:`open_regular`)
    vservo's own bookkeeping files (the lock, a sweep's index and run files) are read only when
    they are regular files, opened without following a link and without blocking (a FIFO
    cannot hang the reader) and up to a bound (``/dev/zero`` cannot exhaust memory).

Locking (:func:`holding_lock`)
    ``.vservo.lock`` is opened (no link followed, regular file only) and locked with
    ``fcntl.flock``; the kernel releases that lock when its holder dies, so a lock left by a
    killed process is taken over by exactly one claimant, never by two. After locking, the
    claimant checks that the name still refers to the file it locked (a releasing holder
    removes it); the pid it writes there is for messages only.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import io
import os
import secrets
import stat
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any, BinaryIO, TextIO

__all__ = [
    "LOCK_FILE",
    "FileError",
    "LockHeld",
    "holding_lock",
    "is_temporary",
    "make_folder",
    "open_append",
    "open_regular",
    "read_regular",
    "remove_temporaries",
    "write_atomic",
    "write_together",
]

LOCK_FILE = ".vservo.lock"
LOCK_READ_BYTES = 32
"""At most this much of a lock file is read (a pid and a newline)."""

Data = bytes | str | Callable[[BinaryIO], Any]
"""What a writer writes: bytes, text (UTF-8) or a function writing into a binary file."""

_TMP_SUFFIX = ".tmp"
_TMP_RANDOM = 16  # hex digits: 64 random bits in every temporary name
_NAME_MAX = 200  # of the target name kept in a temporary name (file names stop at 255 bytes)
_DIR_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC
_REASONS = {
    errno.ENOSPC: "disk full",
    errno.EDQUOT: "disk quota exceeded",
    errno.EFBIG: "file too large (the file size limit was reached)",
    errno.EACCES: "permission denied",
    errno.EPERM: "permission denied",
    errno.EROFS: "read-only file system",
    errno.EISDIR: "a folder is in the way",
    errno.ENOTDIR: "a parent is not a folder",
    errno.ENOENT: "the folder does not exist",
    errno.ELOOP: "a link is in the way (links are not followed here)",
}


class FileError(OSError):
    """A file could not be written or read safely; ``str()`` is one line naming the file."""

    def __init__(self, code: int, message: str) -> None:
        super().__init__(code, message)
        self.message = message

    def __str__(self) -> str:
        return self.message


class LockHeld(Exception):
    """Another live process holds an output folder's lock (``pid`` when it could be read)."""

    def __init__(self, path: Path, pid: int | None) -> None:
        super().__init__(f"{path}: held by {'process ' + str(pid) if pid else 'another process'}")
        self.path = path
        self.pid = pid


def _reason(exc: OSError) -> str:
    """What went wrong in words, with the system's own (``disk full (No space left ...)``)."""
    said = exc.strerror or type(exc).__name__
    plain = _REASONS.get(exc.errno or 0)
    return f"{plain} ({said})" if plain else said


def _error(path: Path, exc: OSError, what: str) -> FileError:
    return FileError(exc.errno or errno.EIO, f"{path}: {what}: {_reason(exc)}")


def _inside(folder: Path, inside: Path | None) -> tuple[Path, tuple[str, ...]]:
    """The trusted folder to open as given, and the names below it to open without links."""
    if inside is None:
        return folder, ()
    try:
        parts = folder.relative_to(inside).parts
    except ValueError:
        raise ValueError(f"{folder} is not inside {inside}") from None
    if ".." in parts:
        raise ValueError(f"{folder}: '..' is not allowed below {inside}")
    return inside, parts


def _open_folder(folder: Path, inside: Path | None, create: bool) -> int:
    """A descriptor of ``folder`` (module docs: links followed only down to ``inside``)."""
    top, parts = _inside(folder, inside)
    if create:
        try:
            top.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _error(top, exc, "cannot create the folder") from None
    try:
        fd = os.open(top, _DIR_FLAGS)
    except OSError as exc:
        raise _error(top, exc, "cannot open the folder") from None
    here = top
    try:
        for name in parts:
            here = here / name
            if create:
                with contextlib.suppress(FileExistsError):
                    os.mkdir(name, 0o777, dir_fd=fd)
            try:
                sub = os.open(name, _DIR_FLAGS | os.O_NOFOLLOW, dir_fd=fd)
            except OSError as exc:
                if exc.errno in (errno.ELOOP, errno.ENOTDIR) and os.path.islink(here):
                    raise FileError(
                        errno.ELOOP, f"{here}: is a link, not a folder (links are not followed)"
                    ) from None
                raise _error(here, exc, "cannot open the folder") from None
            os.close(fd)
            fd = sub
    except BaseException:
        os.close(fd)
        raise
    return fd


def make_folder(folder: str | os.PathLike, inside: str | os.PathLike | None = None) -> Path:
    """Create ``folder`` and its parents if needed; below ``inside`` no link is followed.

    Raises
    ------
    FileError
        A folder cannot be created or opened, or a link stands below ``inside``.
    """
    folder = Path(folder)
    os.close(_open_folder(folder, None if inside is None else Path(inside), create=True))
    return folder


def _temporary_name(name: str) -> str:
    return f".{name[:_NAME_MAX]}.{secrets.token_hex(_TMP_RANDOM // 2)}{_TMP_SUFFIX}"


def is_temporary(name: str) -> bool:
    """Whether ``name`` is one of this module's temporary names (``.x.<16 hex>.tmp``)."""
    if not (name.startswith(".") and name.endswith(_TMP_SUFFIX)):
        return False
    stem = name[: -len(_TMP_SUFFIX)]
    token = stem.rpartition(".")[2]
    return len(token) == _TMP_RANDOM and all(c in "0123456789abcdef" for c in token)


def _write_into(fh: BinaryIO, data: Data) -> None:
    if isinstance(data, str):
        fh.write(data.encode("utf-8"))
    elif isinstance(data, bytes | bytearray | memoryview):
        fh.write(data)
    else:
        data(fh)


def _stage(dir_fd: int, path: Path, data: Data) -> str:
    """Write ``data`` to a new temporary file in ``dir_fd`` (flushed to disk); its name."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
    while True:
        tmp = _temporary_name(path.name)
        try:
            fd = os.open(tmp, flags, 0o666, dir_fd=dir_fd)
        except FileExistsError:  # 64 random bits taken: try another name
            continue
        except OSError as exc:
            raise _error(path, exc, "cannot write") from None
        break
    try:
        with os.fdopen(fd, "wb") as fh:
            _write_into(fh, data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp, dir_fd=dir_fd)
        if isinstance(exc, OSError) and not isinstance(exc, FileError):
            raise _error(path, exc, "cannot write") from None
        raise
    return tmp


def write_together(
    items: Iterable[tuple[str | os.PathLike, Data]], *, inside: str | os.PathLike | None = None
) -> list[Path]:
    """Write every ``(path, data)`` whole, then rename them in order (module docs).

    All paths share one folder. Until every file is whole on the disk no target is touched:
    a full disk or a size limit on any of them leaves all the previous files as they were.

    Raises
    ------
    FileError
        One line: the file, what went wrong, and that the previous files were kept.
    """
    pairs = [(Path(p), d) for p, d in items]
    if not pairs:
        return []
    folder = pairs[0][0].parent
    if any(p.parent != folder for p, _ in pairs):
        raise ValueError("write_together: the files must share one folder")
    dir_fd = _open_folder(folder, None if inside is None else Path(inside), create=False)
    staged: list[str] = []
    try:
        try:
            for path, data in pairs:
                staged.append(_stage(dir_fd, path, data))
        except FileError as exc:
            kept = [p.name for p, _ in pairs if _exists(dir_fd, p.name)]
            note = f"the previous {', '.join(kept)} kept unchanged" if kept else "nothing written"
            raise FileError(
                exc.errno or errno.EIO, f"{exc.message}; the partial file was removed, {note}"
            ) from None
        for path, _ in pairs:  # no rename once one target is known to refuse it
            if _is_folder(dir_fd, path.name):
                raise FileError(errno.EISDIR, f"{path}: cannot replace: a folder is in the way")
        for k, (path, _) in enumerate(pairs):
            try:
                os.replace(staged[k], path.name, src_dir_fd=dir_fd, dst_dir_fd=dir_fd)
            except OSError as exc:
                raise _error(path, exc, "cannot replace") from None
            staged[k] = ""  # renamed: nothing left to remove
        with contextlib.suppress(OSError):
            os.fsync(dir_fd)  # the renames themselves reach the disk
    finally:
        for tmp in staged:
            if tmp:
                with contextlib.suppress(OSError):
                    os.unlink(tmp, dir_fd=dir_fd)
        os.close(dir_fd)
    return [p for p, _ in pairs]


def write_atomic(
    path: str | os.PathLike, data: Data, *, inside: str | os.PathLike | None = None
) -> Path:
    """Replace ``path`` by a file holding ``data``, whole or not at all (module docs).

    Parameters
    ----------
    path : path-like
        The target; a link there is replaced, never followed. Its folder must exist.
    data : bytes, str or callable
        The content: bytes, text (written as UTF-8), or ``write(fh)`` writing into a binary
        file object (``lambda fh: fig.savefig(fh, format="png")``).
    inside : path-like, optional
        A folder above ``path``: no link is followed between it and ``path``.

    Raises
    ------
    FileError
        The file could not be written (one line naming it); the target is unchanged.
    """
    return write_together([(path, data)], inside=inside)[0]


def _is_folder(dir_fd: int, name: str) -> bool:
    try:
        return stat.S_ISDIR(os.stat(name, dir_fd=dir_fd, follow_symlinks=False).st_mode)
    except OSError:
        return False


def _exists(dir_fd: int, name: str) -> bool:
    try:
        os.stat(name, dir_fd=dir_fd, follow_symlinks=False)
    except OSError:
        return False
    return True


def remove_temporaries(folder: str | os.PathLike) -> int:
    """Delete the temporary files a killed writer left in ``folder`` (call it only while
    holding the folder's lock); how many."""
    n = 0
    with contextlib.suppress(FileNotFoundError, NotADirectoryError):
        for entry in os.scandir(folder):
            if is_temporary(entry.name) and not entry.is_dir(follow_symlinks=False):
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(entry.path)
                    n += 1
    return n


def _open_checked(path: Path, flags: int, mode: int = 0o666, follow: bool = False) -> int:
    """``path`` opened without blocking (nor following a link unless ``follow``); a regular
    file or FileError."""
    flags |= os.O_NONBLOCK | os.O_CLOEXEC | (0 if follow else os.O_NOFOLLOW)
    try:
        fd = os.open(path, flags, mode)
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise _error(path, exc, "cannot open") from None
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise FileError(errno.EINVAL, f"{path}: not a regular file (refused)")
    return fd


def read_regular(path: str | os.PathLike, limit: int, *, follow: bool = False) -> bytes:
    """The content of the regular file ``path``, at most ``limit`` bytes.

    A link at ``path`` is refused, or followed when ``follow`` is true (a file the user named).

    Raises
    ------
    FileNotFoundError
        No such file.
    FileError
        A link (unless ``follow``), FIFO, device or folder at ``path``, or a file larger
        than ``limit``.
    """
    path = Path(path)
    fd = _open_checked(path, os.O_RDONLY, follow=follow)
    try:
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    finally:
        os.close(fd)
    if size > limit:
        raise FileError(errno.EFBIG, f"{path}: larger than {limit} bytes (refused)")
    return b"".join(chunks)


def open_regular(path: str | os.PathLike) -> TextIO:
    """The regular file ``path`` (no link followed) open for reading text (UTF-8, undecodable
    bytes replaced).

    Raises
    ------
    FileNotFoundError
        No such file.
    FileError
        A link, FIFO, device or folder at ``path``.
    """
    fd = _open_checked(Path(path), os.O_RDONLY)
    return io.open(fd, encoding="utf-8", errors="replace")  # noqa: UP020 (an fd, not a path)


def open_append(path: str | os.PathLike) -> TextIO:
    """The regular file ``path`` (created if needed, no link followed) open for appending
    UTF-8 text; each ``write`` lands at the end (its descriptor can also ``os.pread``).

    Raises
    ------
    FileError
        A link, FIFO, device or folder at ``path``, or it cannot be created.
    """
    path = Path(path)
    try:
        fd = _open_checked(path, os.O_RDWR | os.O_APPEND | os.O_CREAT)
    except FileNotFoundError as exc:
        raise _error(path, exc, "cannot create") from None
    return io.open(fd, "a", encoding="utf-8")  # noqa: UP020 (an fd, not a path)


def _holder(fd: int) -> int | None:
    text = os.pread(fd, LOCK_READ_BYTES, 0).decode("ascii", "replace").split()
    return int(text[0]) if text and text[0].isdigit() and 0 < int(text[0]) < 1 << 31 else None


def _acquire(folder: str | os.PathLike) -> int:
    """Take ``folder``'s lock (module docs); the descriptor to give :func:`_release`."""
    path = Path(folder) / LOCK_FILE
    while True:
        try:
            fd = _open_checked(path, os.O_RDWR | os.O_CREAT, 0o666)
        except FileNotFoundError as exc:  # the folder itself is missing
            raise _error(path, exc, "cannot create the lock") from None
        try:
            info = os.fstat(fd)
            if info.st_nlink > 1:
                raise FileError(errno.EMLINK, f"{path}: has other names (hard links): refused")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise LockHeld(path, _holder(fd)) from None
            try:
                now = os.stat(path, follow_symlinks=False)
            except FileNotFoundError:
                now = None
            if now is None or (now.st_dev, now.st_ino) != (info.st_dev, info.st_ino):
                os.close(fd)  # its holder removed it while releasing: lock the new one
                continue
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            return fd
        except BaseException:
            with contextlib.suppress(OSError):
                os.close(fd)
            raise


def _release(folder: str | os.PathLike, fd: int) -> None:
    """Remove ``folder``'s lock file (while still holding it) and release the lock."""
    path = Path(folder) / LOCK_FILE
    try:
        info, now = os.fstat(fd), os.stat(path, follow_symlinks=False)
        if (now.st_dev, now.st_ino) == (info.st_dev, info.st_ino):
            os.unlink(path)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def holding_lock(folder: str | os.PathLike) -> Iterator[None]:
    """Hold ``folder``'s lock for the ``with`` block (module docs).

    Raises
    ------
    LockHeld
        A live process holds it.
    FileError
        The lock file is a link, FIFO, device or has other names (hard links), or cannot be
        created.
    """
    fd = _acquire(folder)
    try:
        yield
    finally:
        _release(folder, fd)
