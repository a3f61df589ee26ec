"""The archive attacks of the hostile corpus (make_corpus.py adds them to ``GENERATED``): every one
a ``.zip`` that Facet's one ZIP reader (app/mesh/archive.py) must refuse with a clear 4xx.

Built at test time: the deflated ones depend on the zlib at hand, and one has 4097 entries."""

from __future__ import annotations

import io
import struct
import zipfile
from collections.abc import Callable

OBJ = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"
BOMB_BYTES = 48 << 20  # a run of zeros: deflates about 1000 times
LIED_SIZE = 100_000  # what the lying header claims the bomb inflates to


Entry = tuple[str | zipfile.ZipInfo, bytes]  # a name (or a ZipInfo) and the bytes


def archive(entries: list[Entry], compression: int = zipfile.ZIP_DEFLATED) -> bytes:
    """A ZIP of ``entries`` with fixed timestamps."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression) as z:
        for name, data in entries:
            info = name if isinstance(name, zipfile.ZipInfo) else zipfile.ZipInfo(name, (1980, 1, 1, 0, 0, 0))
            info.compress_type = compression
            z.writestr(info, data)
    return buf.getvalue()


def bomb() -> bytes:
    return archive([("model.obj", OBJ + b"#" + b"\0" * BOMB_BYTES)])


def lying_bomb() -> bytes:
    """The bomb whose local and central headers claim it inflates to ``LIED_SIZE`` bytes."""
    data = bytearray(bomb())
    central = data.rfind(b"PK\x01\x02")
    struct.pack_into("<I", data, central + 24, LIED_SIZE)  # central directory: uncompressed size
    struct.pack_into("<I", data, 22, LIED_SIZE)  # local header: uncompressed size
    return bytes(data)


def many_entries() -> bytes:
    return archive([("model.obj", OBJ)] + [(f"m/{i}.txt", b"") for i in range(4096)], zipfile.ZIP_STORED)


def named(name: str) -> Callable[[], bytes]:
    return lambda: archive([("model.obj", OBJ), (name, OBJ)])


def symlink() -> bytes:
    link = zipfile.ZipInfo("model.mtl", (1980, 1, 1, 0, 0, 0))
    link.create_system = 3  # Unix: the mode is in the high 16 bits
    link.external_attr = 0o120777 << 16
    return archive([("model.obj", b"mtllib model.mtl\n" + OBJ), (link, b"/etc/passwd")])


def nested() -> bytes:
    return archive([("inner.zip", archive([("model.obj", OBJ)]))])


def nested_by_content() -> bytes:
    """A nested archive whose name does not say so: the mesh entry's bytes are a ZIP."""
    return archive([("model.obj", archive([("model.obj", OBJ)]))])


def truncated() -> bytes:
    whole = archive([("model.obj", OBJ * 200)])
    return whole[: len(whole) // 2]


# name -> (builder, expected status, substring of the message, what)
ARCHIVES: dict[str, tuple[Callable[[], bytes], int, str, str]] = {
    "zip_bomb.zip": (bomb, 413, "zip bomb", "a mesh entry of 48 MiB inflating ~1000 times"),
    "zip_bomb_lying_header.zip": (lying_bomb, 422, "CRC", "that entry, its headers claiming 100 kB"),
    "zip_4097_entries.zip": (many_entries, 413, "entries", "4097 entries, one over the limit"),
    "zip_dotdot.zip": (named("../evil.obj"), 422, "'..'", "an entry named ../evil.obj"),
    "zip_absolute.zip": (named("/tmp/evil.obj"), 422, "absolute", "an entry named /tmp/evil.obj"),
    "zip_backslash.zip": (named("a\\..\\evil.obj"), 422, "backslash", "an entry named a\\..\\evil.obj"),
    "zip_drive.zip": (named("C:/evil.obj"), 422, "drive", "an entry named C:/evil.obj"),
    "zip_symlink.zip": (symlink, 422, "symbolic link", "the MTL entry a symbolic link to /etc/passwd"),
    "zip_nested.zip": (nested, 422, "nested", "a zip inside the zip"),
    "zip_nested_content.zip": (nested_by_content, 422, "nested", "a mesh entry whose bytes are a zip"),
    "zip_truncated.zip": (truncated, 422, "truncated", "the first half of a zip"),
}
