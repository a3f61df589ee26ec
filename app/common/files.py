"""Writing files so that a reader never sees a partial one: temp file in the target folder,
fsync, rename (atomic on POSIX), fsync of the folder; ``write_atomic_under`` also keeps the file
inside a root folder (no step through a symbolic link: the batch's outputs). The file gets the
usual permissions (0666 less the umask) before it appears, not the private 0600 of a temp file.

``durable=False`` leaves out the two fsyncs (the rename still makes the file appear whole to any
reader and after a killed process); ``sync_filesystem`` then makes a whole group of such files
durable in one call, as the batch does before it records them (app/batch/manifest.py)."""

from __future__ import annotations

import ctypes
import errno
import os
import secrets
import stat
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


DEFAULT_MODE = 0o666 & ~_umask()  # read once: os.umask can only be read by setting it


class UnsafeOutput(OSError):
    """An output that would be written through a symbolic link (a folder or the file itself) or
    over something that is not a regular file: nothing is written."""


_FOLDER_FLAGS = os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def _write_in(folder_fd: int, name: str, data: bytes, mode: int, durable: bool) -> None:
    """Temp file ``.<name>.<random>.tmp`` in the folder open as ``folder_fd`` (created exclusively,
    following no link), data, mode, rename onto ``name`` in the same folder (``renameat`` replaces
    the name itself, never what a link there points at), fsyncs when ``durable``."""
    temp = f".{name}.{secrets.token_hex(6)}.tmp"
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | os.O_CLOEXEC
    fd = os.open(temp, flags, 0o600, dir_fd=folder_fd)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            os.fchmod(handle.fileno(), mode)
            handle.flush()
            if durable:
                os.fsync(handle.fileno())
        os.replace(temp, name, src_dir_fd=folder_fd, dst_dir_fd=folder_fd)
    except BaseException:
        try:
            os.unlink(temp, dir_fd=folder_fd)
        except FileNotFoundError:
            pass
        raise
    if durable:
        try:
            os.fsync(folder_fd)
        except OSError:
            pass


def write_atomic(
    path: str | os.PathLike, data: bytes, mode: int = DEFAULT_MODE, durable: bool = True
) -> Path:
    """Write ``path`` whole or not at all (its folder is created if missing)."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    folder.mkdir(parents=True, exist_ok=True)
    folder_fd = os.open(folder, _FOLDER_FLAGS)
    try:
        _write_in(folder_fd, target.name, data, mode, durable)
    finally:
        os.close(folder_fd)
    return target


def _open_folders(root: str | os.PathLike, parts: list[str]) -> int:
    """An fd on ``root/parts...``: each folder created if missing and opened relative to the one
    before with ``O_NOFOLLOW``, so no step goes through a symbolic link (``root`` itself is the
    caller's choice and may be one). UnsafeOutput for a link, a non-folder or a ``..``."""
    fd = os.open(root, _FOLDER_FLAGS)
    try:
        for part in parts:
            if part in ("", ".", ".."):
                raise UnsafeOutput(errno.EINVAL, f"the output path has a {part!r} step")
            try:
                os.mkdir(part, 0o777, dir_fd=fd)
            except FileExistsError:
                pass
            try:
                inner = os.open(part, _FOLDER_FLAGS | _NOFOLLOW, dir_fd=fd)
            except OSError as exc:
                if exc.errno in (errno.ELOOP, errno.ENOTDIR):
                    raise UnsafeOutput(exc.errno, f"{part!r} is a symbolic link or not a folder; "
                                                  "nothing is written through it") from None
                raise
            os.close(fd)
            fd = inner
        return fd
    except BaseException:
        os.close(fd)
        raise


def write_atomic_under(
    root: str | os.PathLike, rel: str, data: bytes, mode: int = DEFAULT_MODE, durable: bool = True
) -> None:
    """``write_atomic`` of ``root/rel`` (``rel``: POSIX separators) that stays inside ``root``: every
    folder on the way is entered relative to the one before without following a link, the file
    is created and renamed relative to its folder's fd, and an existing link (or non-file) at the
    target gets no output (UnsafeOutput). Race-free: a folder swapped for a link at any moment is
    either refused or was already entered as the real folder, and the rename never follows."""
    *folders, name = rel.split("/")
    folder_fd = _open_folders(root, folders)
    try:
        if name in ("", ".", ".."):
            raise UnsafeOutput(errno.EINVAL, f"the output name {name!r} is not a file name")
        try:
            existing = os.stat(name, dir_fd=folder_fd, follow_symlinks=False)
        except FileNotFoundError:
            existing = None
        if existing is not None and not stat.S_ISREG(existing.st_mode):
            what = "a symbolic link" if stat.S_ISLNK(existing.st_mode) else "not a regular file"
            raise UnsafeOutput(errno.EEXIST, f"{name!r} is {what}; it is left as it is")
        _write_in(folder_fd, name, data, mode, durable)
    finally:
        os.close(folder_fd)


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
