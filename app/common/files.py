"""Writing files so that a reader never sees a partial one: temp file in the target folder,
fsync, rename (atomic on POSIX), fsync of the folder. The file gets the usual permissions
(0666 less the umask) before it appears, not the private 0600 of a temp file.

``durable=False`` leaves out the two fsyncs (the rename still makes the file appear whole to any
reader and after a killed process); ``sync_filesystem`` then makes a whole group of such files
durable in one call, as the batch does before it records them (app/batch/manifest.py)."""

from __future__ import annotations

import ctypes
import os
import tempfile
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


DEFAULT_MODE = 0o666 & ~_umask()  # read once: os.umask can only be read by setting it


def write_atomic(
    path: str | os.PathLike, data: bytes, mode: int = DEFAULT_MODE, durable: bool = True
) -> Path:
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            os.fchmod(handle.fileno(), mode)
            handle.flush()
            if durable:
                os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    if not durable:
        return target
    try:
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:
        pass
    return target


def _libc_syncfs() -> object | None:
    try:
        return ctypes.CDLL(None, use_errno=True).syncfs
    except (OSError, AttributeError):  # not Linux/glibc
        return None


_SYNCFS = _libc_syncfs()


def sync_filesystem(folder: str | os.PathLike) -> None:
    """Make every file written so far on ``folder``'s filesystem durable (Linux ``syncfs``: data
    and metadata, renames included), else everything (``os.sync``)."""
    if _SYNCFS is not None:
        fd = os.open(folder, os.O_RDONLY)
        try:
            if _SYNCFS(fd) == 0:  # type: ignore[operator]
                return
        finally:
            os.close(fd)
    os.sync()
