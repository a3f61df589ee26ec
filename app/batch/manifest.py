"""The batch manifest: a JSONL file, one record per output thumbnail, appended and fsynced in
small groups (a quarter of a second or 64 records), each after the PNGs it describes were made
durable, so that a line never names a PNG that a power cut could lose and a killed run loses at
most its last group of lines (a resume renders those files again).

A later run reads it back (last record per output wins; a torn last line is ignored) to decide
what is up to date: a record is current when its source hash, scene digest and view match and
the PNG it describes is on disk with the recorded size and sha256.
"""

from __future__ import annotations

import hashlib
import os
import stat
import threading
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import IO, Literal

from pydantic import BaseModel, ConfigDict, ValidationError

from app.common.errors import UsageError
from app.common.files import sync_filesystem

# ok, or why not: the file could not be read (missing, refused, over a size limit), it is not a
# valid mesh, the render failed (or its worker died), it outlasted --timeout, the image could not be
# written; "failed" is what manifests written before these statuses say
Status = Literal["ok", "read_failed", "mesh_error", "render_failed", "timeout", "write_failed"]
STATUSES: tuple[str, ...] = Status.__args__  # type: ignore[attr-defined]


class Record(BaseModel):
    """One output of one source file: the one result record of a batch render (the worker makes
    it, the engines carry it, the runner counts it, the manifest stores it)."""

    model_config = ConfigDict(extra="ignore")

    source: str  # the source file's path as found (absolute)
    source_sha256: str | None  # None when the file could not be read
    scene: str  # sha256 of the canonical scene JSON with this view's camera applied
    view: str  # iso, front, top, side, turn000...
    output: str  # the PNG's path relative to the output folder (POSIX separators)
    status: Status | Literal["failed"]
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


def read_records(path: str | os.PathLike[str]) -> dict[str, Record]:
    """The last record of each output in the manifest; unreadable lines are skipped."""
    records: dict[str, Record] = {}
    try:
        fd = open_regular(path, os.O_RDONLY)
    except FileNotFoundError:
        return records
    except OSError as exc:
        raise ManifestError(f"{path}: the manifest cannot be read ({exc.strerror or exc}; "
                            "a symbolic link is not followed)") from None
    with os.fdopen(fd, "rb") as handle:
        for line in handle:
            if not line.endswith(b"\n"):
                break  # a torn last line from a killed run
            try:
                record = Record.model_validate_json(line)
            except ValidationError:
                continue
            records[record.output] = record
    return records


def png_complete(path: Path, record: Record) -> bool:
    """The PNG described by an ok record exists as a regular file (not a link), with the recorded
    size and content hash."""
    if record.png_bytes is None:
        return False
    try:
        fd = open_regular(path, os.O_RDONLY)
    except (OSError, ManifestError):
        return False
    with os.fdopen(fd, "rb") as handle:
        return os.fstat(fd).st_size == record.png_bytes and _sha256_of(handle) == record.png_sha256


class ManifestWriter:
    """Appends records in groups. Before a group's lines are written and fsynced, the files under
    ``outputs`` are made durable (one ``syncfs``: the PNGs were written without their own fsyncs);
    a group is committed at ``group_records`` records, or ``group_s`` seconds after its first (a
    background thread commits a stale one), and on ``close``."""

    def __init__(self, path: str | os.PathLike[str], outputs: str | os.PathLike[str] | None = None,
                 group_s: float = 0.25, group_records: int = 64):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.outputs, self.group_s, self.group_records = outputs, group_s, group_records
        try:
            fd = open_regular(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        except OSError as exc:
            raise ManifestError(f"{self.path}: the manifest cannot be written ({exc.strerror or exc}; "
                                "a symbolic link is not followed)") from None
        self._handle: IO[bytes] = os.fdopen(fd, "ab")
        self._repair_tail()
        self._lock = threading.Lock()
        self._pending: list[bytes] = []
        self._since = 0.0  # monotonic time of the oldest pending line
        self._closed = threading.Event()
        self._flusher = threading.Thread(target=self._flush_stale, name="manifest", daemon=True)
        self._flusher.start()

    def _repair_tail(self) -> None:
        """A run killed mid-line left a partial line: end it so the next record starts afresh."""
        size = self._handle.tell()
        if size == 0:
            return
        with open(self.path, "rb") as reader:
            reader.seek(size - 1)
            last = reader.read(1)
        if last != b"\n":
            self._write(b"\n")

    def _write(self, data: bytes) -> None:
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
        self._handle.close()

    def __enter__(self) -> ManifestWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
