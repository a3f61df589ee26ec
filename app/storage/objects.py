"""Objects on a remote store through fsspec: open the filesystem of a Location, judge an object
from the backend's ``info`` before reading it, read it bounded, list a prefix, write an object
whole, remove one.

Local paths never come here: they stay on plain ``os`` calls (app/mesh/siblings.py's
``open_inside``: ``O_NOFOLLOW | O_NONBLOCK``, ``fstat`` regular within the limit, the real path
inside the folder walked; app/common/files.py's ``write_atomic_under``), because fsspec's local
backend has none of those rules and costs a few hundred microseconds per file more — at 256²
the batch runs at the floor's rate. ``app.storage.io`` puts both behind one interface.

A remote "regular file" is an object whose ``info`` says ``type == "file"``; a "folder" (a
prefix, or a zero-byte folder marker) is not read. An object's size is judged from ``info`` and
the read itself asks for at most ``limit + 1`` bytes (a ranged GET), so an object that grew
between the two is caught without reading it all. Writes are one ``pipe_file``: an S3 PUT
(multipart above 100 MB, which also appears whole or not at all), a GCS or Azure upload that
likewise becomes visible only when complete.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator
from typing import Any

from app.storage.location import REMOTE_SCHEMES, Location, StorageError


class ObjectUnreadable(Exception):
    """An object that is not read, and why (one clause, as app/mesh/siblings.Unreadable)."""


class ObjectMissing(ObjectUnreadable):
    """No object by that name."""


def import_backend(location: Location) -> Any:
    """The fsspec module, with the backend of ``location`` imported (StorageError naming the
    package if it is missing). A batch calls it before forking its workers, so that they start
    with the backend imported (s3fs with botocore: ~0.5 s a process)."""
    module = REMOTE_SCHEMES.get(location.scheme, "fsspec")
    try:
        fsspec = importlib.import_module("fsspec")
        if module != "fsspec":
            importlib.import_module(module)
    except ImportError:
        raise StorageError(f"{location.url[:120]}: the {location.scheme}:// backend needs the "
                           f"'{module}' package: pip install 'facet[cloud]'", field="source") from None
    return fsspec


def filesystem(location: Location) -> tuple[Any, str]:
    """(fsspec filesystem, path inside it) of a remote location. fsspec caches one instance per
    process and options (and makes a fresh one after a fork); listings are not cached, so an
    object written by another process or replica is seen at once."""
    fsspec = import_backend(location)
    options = {"use_listings_cache": False, **dict(location.options)}
    try:
        fs, path = fsspec.core.url_to_fs(location.url, **options)
    except (TypeError, ValueError) as exc:
        raise StorageError(f"{location.url[:120]}: bad storage options ({exc})",
                           field="storage_option") from None
    return fs, path


def _info(fs: Any, path: str) -> dict[str, Any]:
    try:
        return dict(fs.info(path))
    except FileNotFoundError:
        raise ObjectMissing("there is no such object") from None
    except OSError as exc:
        raise ObjectUnreadable(f"it cannot be looked at ({exc})") from None


def judged_size(location: Location, limit: int) -> int:
    """The size of the object at ``location`` by the backend's ``info``: ObjectUnreadable unless
    it is an object (not a prefix) of at most ``limit`` bytes."""
    fs, path = filesystem(location)
    info = _info(fs, path)
    if info.get("type") != "file":
        raise ObjectUnreadable("it is not a regular file (a folder or prefix)")
    size = int(info.get("size") or 0)
    if size > limit:
        raise ObjectUnreadable(f"it has {size} bytes, more than the limit of {limit}")
    return size


def read_object(location: Location, limit: int, listed_size: int | None = None) -> bytes:
    """The bytes of the object at ``location`` judged by ``judged_size``, read with at most
    ``limit + 1`` bytes asked for; ObjectUnreadable (ObjectMissing) otherwise. ``listed_size``:
    the size the backend's listing gave (its ``info`` of each object, ``walk_objects``), which
    judges the object in place of a HEAD: one request less per file; the bounded read still
    refuses an object that grew past ``limit`` since."""
    if listed_size is not None and listed_size > limit:
        raise ObjectUnreadable(f"it has {listed_size} bytes, more than the limit of {limit}")
    size = judged_size(location, limit) if listed_size is None else listed_size
    fs, path = filesystem(location)
    try:
        # a ranged GET bounds the read; an empty object has no range to ask for (416)
        data = bytes(fs.cat_file(path, start=0, end=limit + 1) if size else fs.cat_file(path))
    except FileNotFoundError:
        raise ObjectMissing("there is no such object (removed since it was listed?)") from None
    except OSError as exc:
        raise ObjectUnreadable(f"it cannot be read ({exc})") from None
    if len(data) > limit:
        raise ObjectUnreadable(f"it grew past the limit of {limit} bytes while read")
    return data


def exists(location: Location) -> bool:
    """An object (not a prefix) is there."""
    fs, path = filesystem(location)
    try:
        return bool(fs.isfile(path))
    except OSError:
        return False


def walk_objects(top: Location) -> Iterator[tuple[str, int]]:
    """(path relative to ``top`` with POSIX separators, size) of every object under the prefix
    ``top``, recursively, in name order; folder markers (keys ending in ``/``) left out."""
    fs, root = filesystem(top)
    root = root.rstrip("/")
    try:
        found = fs.find(root, detail=True)
    except FileNotFoundError:
        return
    for path in sorted(found):
        info = found[path]
        rel = path[len(root):].lstrip("/") if path.startswith(root) else ""
        if rel and info.get("type") == "file" and not path.endswith("/"):
            yield rel, int(info.get("size") or 0)


def write_object(location: Location, data: bytes) -> None:
    """The object at ``location`` written whole (one PUT or upload: readers see the old object,
    or none, until it is complete); the write is durable when this returns."""
    fs, path = filesystem(location)
    fs.pipe_file(path, data)


def remove_object(location: Location) -> None:
    fs, path = filesystem(location)
    try:
        fs.rm_file(path)
    except FileNotFoundError:
        pass
