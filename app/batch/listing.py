"""``--from-list FILE``: the inputs of a batch read from a file, one path a line, instead of
walking folders (an inventory, a listing split by prefix elsewhere: docs/scale.md).

A line is a path relative to the list file's folder, or absolute; blank lines and lines starting
with ``#`` are skipped, duplicates dropped. Its thumbnail mirrors the line as written (``cars/a.stl``
-> ``cars/a.png``; an absolute path without its leading ``/``). The driver neither opens nor stats
the files listed: a missing or unreadable one is that file's ``read_failed`` record, made by the
worker that tries to read it."""

from __future__ import annotations

import os
from pathlib import Path, PurePosixPath

from app.batch.plan import BatchError, Source

MAX_LINE = 4096  # bytes: longer is not a path


def listed_sources(list_file: str | os.PathLike[str]) -> list[Source]:
    """The sources a list file names, in its order (BatchError if it cannot be read or a line is
    not a usable path)."""
    try:
        text = Path(list_file).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BatchError(f"--from-list {list_file}: cannot be read ({exc})") from None
    base = Path(list_file).absolute().parent
    sources: list[Source] = []
    seen: set[str] = set()
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#") or line in seen:
            continue
        rel = PurePosixPath(line.lstrip("/"))
        if len(line) > MAX_LINE or "\0" in line or ".." in rel.parts or not rel.name:
            raise BatchError(f"--from-list {list_file}, line {number}: {line[:80]!r} is not a usable path "
                             "(no '..', no NUL, at most 4096 bytes)")
        seen.add(line)
        sources.append(Source(base / line, rel, None))
    return sources
