"""Facet's one reader of untrusted ZIP archives: 3MF packages (app/mesh/threemf_package.py) and
``.zip`` archives read like a folder (app/mesh/archive_folder.py). Nothing is ever extracted to
disk and no entry name is ever used as a path.

Judged from the central directory before anything is inflated (``SafeZip``): not a ZIP or a
damaged one; more than ``ARCHIVE_MAX_ENTRIES`` entries; an encrypted entry; compression other than
stored or deflate; an entry name with a ``..`` segment, a leading ``/``, a backslash, a drive
letter (``C:``) or control characters; two names equal but for case; a symbolic link (the Unix mode
in the entry's external attributes); a nested archive (``.zip``, ``.3mf`` and the like); declared
sizes over ``ARCHIVE_MAX_TOTAL_BYTES`` in all; an entry over ``ARCHIVE_RATIO_FLOOR`` bytes that
claims to inflate more than ``ARCHIVE_MAX_RATIO`` times (a zip bomb).

Checked again WHILE inflating (``SafeZip.read``), whatever the headers say: the entry's own cap,
the archive's total of inflated bytes (every read counts, so entries sharing compressed data
multiply nothing past it) and the ratio. zipfile itself stops at the declared size and then fails
the CRC check, so a header that under-states a size is a damaged entry, found after at most the
declared bytes. Errors are ``MeshError``: 413 for a bound, 422 for a bad archive, each naming the
entry.
"""

from __future__ import annotations

import re
import struct
import zipfile
import zlib
from collections.abc import Iterator
from io import BytesIO

from app.common.errors import MeshError
from app.settings import (
    ARCHIVE_CHUNK_BYTES,
    ARCHIVE_MAX_ENTRIES,
    ARCHIVE_MAX_RATIO,
    ARCHIVE_MAX_TOTAL_BYTES,
    ARCHIVE_RATIO_FLOOR,
    NESTED_ARCHIVE_SUFFIXES,
)

S_IFMT, S_IFLNK = 0o170000, 0o120000
UNIX_SYSTEM = 3  # ZipInfo.create_system of an entry made on Unix: its mode is in external_attr >> 16
_DRIVE = re.compile(r"[A-Za-z]:")
_CONTROL = re.compile("[\x00-\x1f\x7f]")
_DAMAGE = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError, ValueError,
           NotImplementedError, struct.error)


def name_problem(name: str) -> str | None:
    """Why an entry name is refused (a path trick), None for a plain relative name."""
    if not name:
        return "has an empty name"
    if "\\" in name:
        return "has a backslash"
    if name.startswith("/"):
        return "is an absolute path"
    if _DRIVE.match(name):
        return "names a drive"
    if _CONTROL.search(name):
        return "has control characters"
    if ".." in name.split("/"):
        return "climbs out with '..'"
    return None


def is_symlink(info: zipfile.ZipInfo) -> bool:
    return info.create_system == UNIX_SYSTEM and (info.external_attr >> 16) & S_IFMT == S_IFLNK


def _bomb(inflated: int, compressed: int) -> bool:
    """Whether ``inflated`` bytes from ``compressed`` pass the ratio bound (small entries never do)."""
    return inflated > ARCHIVE_RATIO_FLOOR and inflated > ARCHIVE_MAX_RATIO * max(1, compressed)


def shown(name: str) -> str:
    return repr(name[:80])


_END_OF_DIRECTORY = b"PK\x05\x06"  # the end-of-central-directory record's signature
_END_RECORD_BYTES = 22  # its size without the comment (which is at most 65535 bytes)


def declared_entries(data: bytes) -> int | None:
    """The entry count the archive's end-of-central-directory record declares (None: no record
    found, or a ZIP64 count; zipfile's own parse then judges the archive)."""
    start = data.rfind(_END_OF_DIRECTORY, max(0, len(data) - _END_RECORD_BYTES - 65535))
    if start < 0 or len(data) - start < _END_RECORD_BYTES:
        return None
    count = int.from_bytes(data[start + 10:start + 12], "little")  # total entries in the directory
    return None if count == 0xFFFF else count


class SafeZip:
    """An archive's entries after every check of its directory; ``what`` names it in messages
    ("the 3MF package", "the archive"). ``max_total``: inflated bytes allowed over all reads."""

    def __init__(self, data: bytes, what: str, max_total: int = ARCHIVE_MAX_TOTAL_BYTES):
        self.what, self.max_total, self.inflated = what, max_total, 0
        if not data.startswith(b"PK"):
            raise MeshError(f"{what} is not a ZIP archive: it does not start like one")
        declared = declared_entries(data)
        if declared is not None and declared > ARCHIVE_MAX_ENTRIES:  # before zipfile parses them all
            raise MeshError(f"{what} has {declared} entries, more than the limit of "
                            f"{ARCHIVE_MAX_ENTRIES}", 413)
        try:
            self.zip = zipfile.ZipFile(BytesIO(data))
            entries = self.zip.infolist()
        except _DAMAGE as exc:
            raise MeshError(f"{what} is not a valid ZIP archive: truncated or damaged ({exc})") from exc
        if len(entries) > ARCHIVE_MAX_ENTRIES:
            raise MeshError(f"{what} has {len(entries)} entries, more than the limit of "
                            f"{ARCHIVE_MAX_ENTRIES}", 413)
        self.entries: dict[str, zipfile.ZipInfo] = {}
        for info in entries:
            self._check(info)
        total = sum(info.file_size for info in entries)
        if total > max_total:
            raise MeshError(f"{what} claims {total} uncompressed bytes, more than the limit of {max_total}",
                            413)

    def _check(self, info: zipfile.ZipInfo) -> None:
        name, entry = info.filename, f"{self.what} entry {shown(info.filename)}"
        problem = name_problem(name)
        if problem is not None:
            raise MeshError(f"{entry} {problem}; refused")
        if is_symlink(info):
            raise MeshError(f"{entry} is a symbolic link; refused")
        if name.lower().rstrip("/").endswith(NESTED_ARCHIVE_SUFFIXES):
            raise MeshError(f"{entry} is an archive inside the archive; nested archives are refused")
        if info.flag_bits & 0x1:
            raise MeshError(f"{entry} is encrypted")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise MeshError(f"{entry} uses ZIP compression method {info.compress_type}; only stored and "
                            "deflate are read")
        if _bomb(info.file_size, info.compress_size):
            raise MeshError(f"{entry} claims to inflate {info.file_size // max(1, info.compress_size)} times "
                            f"(a zip bomb?); the limit is {ARCHIVE_MAX_RATIO}", 413)
        key = name.lower()
        if key in self.entries and not info.is_dir():
            raise MeshError(f"{self.what} has two entries named {shown(name)} (case ignored)")
        self.entries[key] = info

    def files(self) -> list[zipfile.ZipInfo]:
        """The entries that are files (not folders), in archive order."""
        return [info for info in self.entries.values() if not info.is_dir()]

    def read(self, info: zipfile.ZipInfo, cap: int) -> Iterator[bytes]:
        """The entry's bytes in chunks; 413 past ``cap``, past the archive's total or past the ratio
        bound, counted on the bytes inflated (never the header); 422 for a damaged entry."""
        done, entry = 0, f"{self.what} entry {shown(info.filename)}"
        try:
            with self.zip.open(info) as stream:
                while chunk := stream.read(min(ARCHIVE_CHUNK_BYTES, cap + 1 - done)):
                    done += len(chunk)
                    self.inflated += len(chunk)
                    if done > cap:
                        raise MeshError(f"{entry} inflates past {cap} bytes, the limit", 413)
                    if self.inflated > self.max_total:
                        raise MeshError(f"{self.what} inflates past {self.max_total} bytes in all", 413)
                    if _bomb(done, info.compress_size):
                        raise MeshError(f"{entry} inflates more than {ARCHIVE_MAX_RATIO} times its "
                                        "compressed size (a zip bomb?)", 413)
                    yield chunk
        except MeshError:
            raise
        except _DAMAGE as exc:
            raise MeshError(f"{entry} is damaged ({str(exc)[:100] or type(exc).__name__})") from exc

    def read_bytes(self, info: zipfile.ZipInfo, cap: int) -> bytes:
        return b"".join(self.read(info, cap))
