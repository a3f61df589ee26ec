"""The one framing of every content hash: domain-separated and length-prefixed, so that no two
different inputs share a hash by construction (docs/formats.md, "Content hashes").

A hash is ``sha256(frame(tag, fields))`` where

    frame(tag, fields) = tag ‖ 0x00 ‖ for each field: u64_le(len(field)) ‖ field

``tag`` names what is hashed and its version (ASCII, no NUL): the NUL ends it, so no tag is a
prefix of another's frame; each field carries its own length, so the split into fields is read
back from the bytes alone (``unframe``). What the fields are is fixed per tag:

- ``facet/mesh-v2``: the mesh file's bytes, then for each sibling file sorted by name, the name
  (UTF-8) and the bytes: ``[data, name1, bytes1, name2, bytes2, ...]``;
- ``facet/arrays-v2``: a mesh from arrays (app/mesh/model.py ``mesh_from_arrays``), see
  ``array_fields``;
- ``facet/etag-v1``: the parts of an HTTP ETag (app/service/state.py), as UTF-8;
- reserved for what is coming: ``facet/texture-v1`` (one image file's bytes) and
  ``facet/archive-v1`` (an archive's bytes). A mesh read from a .zip is hashed as ``facet/mesh-v2``
  of what was read (the entry's bytes and its siblings), so it shares the hash of the same files
  in a folder (app/mesh/archive_folder.py); the archive tag is unused.

Hashing streams the fields into sha256 (``FramedHash``): nothing is concatenated in memory.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

MESH_TAG = b"facet/mesh-v2"
ARRAYS_TAG = b"facet/arrays-v2"
ETAG_TAG = b"facet/etag-v1"
TEXTURE_TAG = b"facet/texture-v1"  # reserved: one texture image's bytes
ARCHIVE_TAG = b"facet/archive-v1"  # reserved: one archive's bytes
LENGTH_BYTES = 8  # each field's length: unsigned 64-bit little-endian


def _length(size: int) -> bytes:
    return size.to_bytes(LENGTH_BYTES, "little")


def _check_tag(tag: bytes) -> None:
    if not tag or b"\0" in tag:
        raise ValueError("a content-hash tag is a non-empty name without NUL bytes")


class FramedHash:
    """sha256 of ``frame(tag, fields)``, fed one field at a time (or one field in blocks)."""

    def __init__(self, tag: bytes):
        _check_tag(tag)
        self._sha = hashlib.sha256(tag + b"\0")

    def add(self, field: bytes) -> FramedHash:
        self._sha.update(_length(len(field)))
        self._sha.update(field)
        return self

    def add_blocks(self, size: int, blocks: Iterable[bytes]) -> FramedHash:
        """One field of ``size`` bytes given in blocks (a file read in pieces); ValueError when the
        blocks do not add up to ``size`` (the file changed while it was read)."""
        self._sha.update(_length(size))
        seen = 0
        for block in blocks:
            seen += len(block)
            if seen > size:
                break
            self._sha.update(block)
        if seen != size:
            raise ValueError(f"expected {size} bytes, read {seen}")
        return self

    def hexdigest(self) -> str:
        return self._sha.hexdigest()


def frame(tag: bytes, fields: Iterable[bytes]) -> bytes:
    """The framed bytes whose sha256 is the hash (for the spec and its tests; hashing streams)."""
    _check_tag(tag)
    return tag + b"\0" + b"".join(_length(len(field)) + field for field in fields)


def unframe(blob: bytes) -> tuple[bytes, list[bytes]]:
    """``frame``'s inverse: (tag, fields); ValueError for bytes that are not a frame."""
    tag, nul, rest = blob.partition(b"\0")
    if not nul:
        raise ValueError("no NUL after the tag")
    fields: list[bytes] = []
    at = 0
    while at < len(rest):
        if at + LENGTH_BYTES > len(rest):
            raise ValueError("a length prefix is cut short")
        size = int.from_bytes(rest[at:at + LENGTH_BYTES], "little")
        at += LENGTH_BYTES
        if at + size > len(rest):
            raise ValueError("a field is cut short")
        fields.append(rest[at:at + size])
        at += size
    return tag, fields


def digest(tag: bytes, fields: Iterable[bytes]) -> str:
    """sha256 hex of ``frame(tag, fields)``."""
    framed = FramedHash(tag)
    for field in fields:
        framed.add(field)
    return framed.hexdigest()


def _name_bytes(name: str) -> bytes:
    return name.encode("utf-8", "surrogatepass")  # injective, even for names from os.fsdecode


def sibling_fields(siblings: Mapping[str, bytes] | None) -> list[bytes]:
    """[name1, bytes1, name2, bytes2, ...], sorted by name: the fields after a mesh's data."""
    found = siblings or {}
    return [part for name in sorted(found) for part in (_name_bytes(name), found[name])]


def mesh_fields(data: bytes, siblings: Mapping[str, bytes] | None = None) -> list[bytes]:
    """The fields of ``facet/mesh-v2``: the mesh bytes, then the sorted (name, bytes) of its
    siblings (none for a self-contained file)."""
    return [data, *sibling_fields(siblings)]


def content_digest(data: bytes, siblings: Mapping[str, bytes] | None = None) -> str:
    """The content hash of a mesh file with the files beside it it names (an OBJ's MTL, a glTF's
    buffers): sha256 hex of ``frame(MESH_TAG, mesh_fields(data, siblings))``."""
    return digest(MESH_TAG, mesh_fields(data, siblings))


def mesh_file_digest(size: int, blocks: Iterable[bytes]) -> str:
    """``content_digest(data)`` of a self-contained file of ``size`` bytes read in ``blocks``."""
    return FramedHash(MESH_TAG).add_blocks(size, blocks).hexdigest()


def array_fields(arrays: Sequence[np.ndarray | None], parts: str | None) -> list[bytes]:
    """The fields of ``facet/arrays-v2``: for each array slot in its fixed order (vertices, faces,
    normals, face parts, corner colours, corner texture coordinates), a header ``dtype shape``
    (``<f8 (8, 3)``) and the C-order bytes, or two empty fields where the slot is empty; then the
    parts' repr ("" for none)."""
    fields: list[bytes] = []
    for array in arrays:
        if array is None:
            fields += [b"", b""]
        else:
            contiguous = np.ascontiguousarray(array)
            fields += [f"{contiguous.dtype.str} {contiguous.shape}".encode(), contiguous.tobytes()]
    return [*fields, (parts or "").encode()]


def arrays_digest(arrays: Sequence[np.ndarray | None], parts: str | None) -> str:
    return digest(ARRAYS_TAG, array_fields(arrays, parts))


def etag_digest(parts: Iterable[str]) -> str:
    """sha256 hex of the ETag's parts (mesh hash, canonical scene, PNG settings, version)."""
    return digest(ETAG_TAG, (part.encode("utf-8", "surrogatepass") for part in parts))
