"""The batch manifest: a JSONL file, one record per output thumbnail, appended and fsynced in
small groups (a quarter of a second or 64 records), each after the PNGs it describes were made
durable, so that a line never names a PNG that a power cut could lose and a killed run loses at
most its last group of lines (a resume renders those files again).

A later run reads it back (last record per output wins; a torn last line is ignored) to decide
what is up to date: a record is current when its source hash, scene digest and view match and
the PNG it describes is on disk with the recorded size and sha256.

Durability per backend: on a file system, ``syncfs`` of the outputs' filesystem, then the group's
lines, fsynced (so a line never names a PNG a power cut could lose). On an object store (a
remote manifest URL) each PNG's PUT has returned, durable, before its result is recorded, and a
group of lines is one *part object* written whole (app/storage/part_log.py); the run's end
rewrites ``manifest.jsonl`` whole from the base and its parts. A killed run loses at most its last
group on either.
"""

from __future__ import annotations

import hashlib
import os
import stat
import threading
import time
from collections.abc import Iterable
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Literal

from pydantic import BaseModel, ConfigDict, ValidationError

from app.common.errors import UsageError
from app.common.files import sync_filesystem
from app.storage import Location
from app.storage.io import read_output
from app.storage.part_log import PartLog


class Record(BaseModel):
    """One output of one source file."""

    model_config = ConfigDict(extra="ignore")

    source: str  # the source file's path as found (absolute)
    source_sha256: str | None  # None when the file could not be read
    scene: str  # sha256 of the canonical scene JSON with this view's camera applied
    view: str  # iso, front, top, side, turn000...
    output: str  # the PNG's path relative to the output folder (POSIX separators)
    status: Literal["ok", "failed"]
    reason: str | None = None  # why it failed (or which shading mode auto chose)
    width: int | None = None
    height: int | None = None
    png_bytes: int | None = None  # the image file's size (whatever its format: the name predates formats)
    png_sha256: str | None = None
    format: str = "png"  # the image file's format: png, webp, avif or jpeg
    variant: str | None = None
    timings: dict[str, float] = {}  # seconds: read, parse, render, encode, write
    notes: list[str] = []  # the loader's notes on the mesh (a missing MTL, textures not sampled)
    engine: str = "local"
    time: str = ""  # UTC, ISO 8601


def now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


class ManifestError(UsageError):
    """The manifest path names a symbolic link or something that is not a regular file."""


def open_regular(path: str | os.PathLike[str], flags: int, mode: int = 0o666) -> int:
    """An fd on ``path`` opened with ``O_NOFOLLOW | O_NONBLOCK`` (a link is refused, a FIFO does not
    block), which must be a regular file: OSError (ELOOP for a link) or ManifestError otherwise."""
    extra = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | os.O_CLOEXEC
    fd = os.open(path, flags | extra, mode)
    if not stat.S_ISREG(os.fstat(fd).st_mode):
        os.close(fd)
        raise ManifestError(f"{path}: not a regular file")
    return fd


def _sha256_of(handle: IO[bytes]) -> str:
    digest = hashlib.sha256()
    while block := handle.read(1 << 20):
        digest.update(block)
    return digest.hexdigest()


def _parse_lines(lines: Iterable[bytes]) -> dict[str, Record]:
    records: dict[str, Record] = {}
    for line in lines:
        if not line.endswith(b"\n"):
            break  # a torn last line from a killed run
        try:
            record = Record.model_validate_json(line)
        except ValidationError:
            continue
        records[record.output] = record
    return records


def read_records(path: str | os.PathLike[str] | Location) -> dict[str, Record]:
    """The last record of each output in the manifest (a local file, or a remote base object
    and its parts); unreadable lines are skipped."""
    if isinstance(path, Location) and not path.local:
        return _parse_lines(PartLog(path).read().splitlines(keepends=True))
    local = path.url if isinstance(path, Location) else path
    try:
        fd = open_regular(local, os.O_RDONLY)
    except FileNotFoundError:
        return {}
    except OSError as exc:
        raise ManifestError(f"{local}: the manifest cannot be read ({exc.strerror or exc}; "
                            "a symbolic link is not followed)") from None
    with os.fdopen(fd, "rb") as handle:
        return _parse_lines(handle)


def png_complete(outdir: Path | Location, rel: str, record: Record) -> bool:
    """The PNG described by an ok record exists as a regular file (not a link) or an object, with
    the recorded size and content hash."""
    if record.png_bytes is None:
        return False
    out = outdir if isinstance(outdir, Location) else Location(str(outdir))
    if not out.local:
        data = read_output(out, rel, record.png_bytes)
        return data is not None and len(data) == record.png_bytes and \
            hashlib.sha256(data).hexdigest() == record.png_sha256
    try:
        fd = open_regular(out.child(rel).url, os.O_RDONLY)
    except (OSError, ManifestError):
        return False
    with os.fdopen(fd, "rb") as handle:
        return os.fstat(fd).st_size == record.png_bytes and _sha256_of(handle) == record.png_sha256


class ManifestWriter:
    """Appends records in groups. Before a group's lines are written and fsynced, the files under
    ``outputs`` are made durable (one ``syncfs``: the PNGs were written without their own fsyncs);
    a group is committed at ``group_records`` records, or ``group_s`` seconds after its first (a
    background thread commits a stale one), and on ``close``."""

    def __init__(self, path: str | os.PathLike[str] | Location,
                 outputs: str | os.PathLike[str] | Location | None = None,
                 group_s: float = 0.25, group_records: int = 64):
        where = path if isinstance(path, Location) else Location(os.fspath(path))
        self.path = Path(where.url) if where.local else where.url
        self._log = None if where.local else PartLog(where)  # a remote manifest: part objects
        local_outputs = outputs.url if isinstance(outputs, Location) and outputs.local else outputs
        self.outputs = None if isinstance(local_outputs, Location) else local_outputs  # synced before lines
        self.group_s, self.group_records = group_s, group_records
        self._handle: IO[bytes] | None = None
        if self._log is None:
            self._open_local(Path(where.url))
        self._lock = threading.Lock()
        self._pending: list[bytes] = []
        self._since = 0.0  # monotonic time of the oldest pending line
        self._closed = threading.Event()
        self._flusher = threading.Thread(target=self._flush_stale, name="manifest", daemon=True)
        self._flusher.start()

    def _open_local(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = open_regular(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        except OSError as exc:
            raise ManifestError(f"{path}: the manifest cannot be written ({exc.strerror or exc}; "
                                "a symbolic link is not followed)") from None
        self._handle = os.fdopen(fd, "ab")
        self._repair_tail()

    def _repair_tail(self) -> None:
        """A run killed mid-line left a partial line: end it so the next record starts afresh."""
        assert self._handle is not None
        size = self._handle.tell()
        if size == 0:
            return
        with open(self.path, "rb") as reader:
            reader.seek(size - 1)
            last = reader.read(1)
        if last != b"\n":
            self._write(b"\n")

    def _write(self, data: bytes) -> None:
        if self._log is not None:
            self._log.append(data)  # one part object, durable when written
            return
        assert self._handle is not None
        self._handle.write(data)
        self._handle.flush()
        os.fsync(self._handle.fileno())

    def append(self, record: Record) -> None:
        line = record.model_dump_json().encode() + b"\n"
        with self._lock:
            if not self._pending:
                self._since = time.monotonic()
            self._pending.append(line)
            if len(self._pending) >= self.group_records:
                self._commit()

    def commit(self) -> None:
        """Make the pending records (and the PNGs they describe) durable now."""
        with self._lock:
            self._commit()

    def _commit(self) -> None:
        if not self._pending:
            return
        if self.outputs is not None:
            sync_filesystem(self.outputs)
        self._write(b"".join(self._pending))
        self._pending = []

    def _flush_stale(self) -> None:
        while not self._closed.wait(self.group_s / 2):
            with self._lock:
                if self._pending and time.monotonic() - self._since >= self.group_s:
                    self._commit()

    def close(self) -> None:
        self._closed.set()
        self._flusher.join()
        with self._lock:
            self._commit()
        if self._log is not None:
            self._log.compact()
        if self._handle is not None:
            self._handle.close()

    def __enter__(self) -> ManifestWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
