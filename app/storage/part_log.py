"""An append-only log of lines on an object store, where an object cannot be appended to: each
append is a new *part object*, written whole; the log is the base object followed by its parts in
name order; ``compact`` rewrites the base whole with every line and removes the parts it took in.

Layout, for a log at ``s3://bucket/out/manifest.jsonl``::

    s3://bucket/out/manifest.jsonl                   the base (what a finished run leaves)
    s3://bucket/out/manifest.jsonl.parts/<t>-<pid>-<n>.jsonl   one per append (t: UTC ns)

Durability: an append is durable when its PUT returns (S3, GCS and Azure Blob are strongly
consistent for new objects); a killed run loses only the append it had not sent. A compaction
killed between its base write and its part removals leaves lines twice, which a reader takes
once (the last record of an output wins, and they are the same records).
Rewriting the whole object on every append would cost O(n²) bytes over a run; parts cost one
small PUT per group of records.
"""

from __future__ import annotations

import os
import time

from app.storage.location import Location
from app.storage.objects import ObjectMissing, read_object, remove_object, walk_objects, write_object

PARTS_SUFFIX = ".parts"
MAX_LOG_BYTES = 4 * 1024 * 1024 * 1024  # one base or part object


class PartLog:
    """``PartLog(location).append(lines)``; ``read()``; ``compact()``."""

    def __init__(self, location: Location):
        self.location = location
        self.parts = Location(location.url + PARTS_SUFFIX, location.options)
        self._sequence = 0

    def part_names(self) -> list[str]:
        return [rel for rel, _ in walk_objects(self.parts) if "/" not in rel and rel.endswith(".jsonl")]

    def _read(self, location: Location) -> bytes:
        try:
            return read_object(location, MAX_LOG_BYTES)
        except ObjectMissing:
            return b""

    def read(self) -> bytes:
        """The base and every part, in order; each ends with a newline."""
        chunks = [self._read(self.location)]
        chunks += [self._read(self.parts.child(name)) for name in self.part_names()]
        return b"".join(chunk if chunk.endswith(b"\n") or not chunk else chunk + b"\n" for chunk in chunks)

    def append(self, lines: bytes) -> None:
        """One part object holding ``lines`` (complete lines), written whole."""
        if not lines:
            return
        self._sequence += 1
        name = f"{time.time_ns():020d}-{os.getpid()}-{self._sequence:06d}.jsonl"
        write_object(self.parts.child(name), lines)

    def compact(self) -> None:
        """The base rewritten whole with the base and all parts, then those parts removed."""
        names = self.part_names()
        if not names:
            return
        chunks = [self._read(self.location)] + [self._read(self.parts.child(name)) for name in names]
        write_object(self.location, b"".join(chunks))
        for name in names:
            remove_object(self.parts.child(name))
