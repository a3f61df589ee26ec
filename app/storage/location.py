"""Where a batch's or the service's files live: a local path or an fsspec URL, and the backend's
options (``--storage-option k=v``, ``--anon``), as one picklable value.

A ``Location`` is a frozen dataclass of strings and scalars, so it travels to worker processes and
Ray actors as it is; each process opens its own filesystem from it (``filesystem``), so no bytes
and no client objects pass through a driver. Local paths (and ``file://`` URLs) stay on plain
``os`` calls (app/storage/objects.py says why); every other supported scheme goes through fsspec,
whose backends read credentials and endpoints from their standard chains (for S3: the
``AWS_*`` variables, ``AWS_ENDPOINT_URL_S3`` / ``AWS_ENDPOINT_URL``, ``~/.aws``, instance roles).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Any

from app.common.errors import UsageError

# schemes read through fsspec, and the extra that provides each backend
REMOTE_SCHEMES = {
    "s3": "s3fs", "s3a": "s3fs", "gs": "gcsfs", "gcs": "gcsfs",
    "az": "adlfs", "abfs": "adlfs", "abfss": "adlfs", "memory": "fsspec",
}
StorageOptions = tuple[tuple[str, Any], ...]  # sorted (name, value): hashable and picklable


class StorageError(UsageError):
    """A location that cannot be used: an unknown scheme, a missing backend, bad options."""


def option_value(text: str) -> Any:
    """A ``--storage-option`` value: JSON where it parses (``true``, ``3``, ``{"a": 1}``), else the
    string itself (``us-east-1``)."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def parse_options(pairs: list[str] | tuple[str, ...] = (), anon: bool = False) -> StorageOptions:
    """``["key=value", ...]`` (and ``--anon``) -> sorted options; StorageError naming a bad pair."""
    options: dict[str, Any] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise StorageError(f"--storage-option {pair[:80]!r}: give it as key=value",
                               field="storage_option")
        options[key.strip()] = option_value(value)
    if anon:
        options["anon"] = True
    return tuple(sorted(options.items()))


@dataclass(frozen=True)
class Location:
    """A folder, prefix or object: ``url`` is an absolute local path or ``scheme://bucket/key``
    (no trailing slash); ``options`` are the fsspec backend's keyword arguments."""

    url: str
    options: StorageOptions = ()

    @property
    def local(self) -> bool:
        return "://" not in self.url

    @property
    def scheme(self) -> str:
        return self.url.partition("://")[0] if not self.local else "file"

    @property
    def name(self) -> str:
        """The last part of the path (a file name)."""
        return self.url.rstrip("/").rsplit("/", 1)[-1]

    def child(self, rel: str) -> Location:
        """``rel`` (POSIX separators, already checked by the caller) under this location."""
        if self.local:
            return Location(os.path.join(self.url, *rel.split("/")), self.options)
        return Location(f"{self.url.rstrip('/')}/{rel}", self.options)

    def parent(self) -> Location:
        """The folder or prefix holding this one (a bucket is its own parent)."""
        if self.local:
            return Location(os.path.dirname(self.url), self.options)
        head = self.url.rpartition("/")[0]
        return Location(head if "://" in head else self.url, self.options)

    def __str__(self) -> str:
        return self.url


def is_url(text: str | os.PathLike[str]) -> bool:
    return "://" in os.fspath(text)


def parse_location(text: str | os.PathLike[str], options: StorageOptions = ()) -> Location:
    """A path or URL as a Location: ``file://`` and plain paths become absolute local paths; a
    remote scheme must be one of ``REMOTE_SCHEMES`` (StorageError otherwise)."""
    raw = os.fspath(text)
    if raw.startswith("file://"):
        return Location(os.path.abspath(raw[len("file://"):] or "/"), options)
    if not is_url(raw):
        return Location(os.path.abspath(raw), options)
    scheme, _, rest = raw.partition("://")
    if scheme.lower() not in REMOTE_SCHEMES:
        known = ", ".join(f"{s}://" for s in REMOTE_SCHEMES)
        raise StorageError(f"{raw[:120]}: unsupported storage scheme {scheme[:20]!r}; use a local path, "
                           f"file://, {known}", field="source")
    rest = rest.strip("/")
    if not rest:
        raise StorageError(f"{raw[:120]}: name a bucket (and a prefix)", field="source")
    return Location(f"{scheme.lower()}://{rest}", options)
