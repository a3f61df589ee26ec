"""The mesh store shared by every replica of the service (``FACET_MESH_STORE``: a folder or an
fsspec URL): each upload, with its siblings, is one object named by its content hash, written
once and whole; any replica reads it back by hash.

Object layout: ``<store>/<hash[:2]>/<hash>.mesh``, the bytes

    FACETMESH1\\n
    {"name": ..., "file_type": ..., "info": {...}, "files": [["", size], ["a.mtl", size], ...]}\\n
    <the mesh file's bytes><each sibling's bytes, in the order listed>

(``""`` is the mesh file itself). Nothing in an object is trusted for what it claims: a read
recomputes ``content_digest(mesh, siblings)`` and an object whose bytes do not hash to its name
(a torn copy, bit rot, a forged object) is ``CorruptStoreObject``, never returned. The header's
``name`` and ``file_type`` are not covered by the hash: the reader treats them as it treats an
upload's file name (app/service/state.py): a display name, and a format that must be one of
Facet's (the parser runs in a sandboxed worker whatever the bytes are). What the mesh is
(triangles, parts) is never taken from the store: the reading replica's worker parses it. A write of a
hash that is there already is skipped, unless the object there is corrupt, which the new one
replaces (so uploading the mesh again heals it).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from app.common.files import write_atomic_under
from app.mesh import content_digest
from app.mesh.siblings import Unreadable, read_beside
from app.settings import FORMATS
from app.storage.location import Location
from app.storage.objects import ObjectMissing, ObjectUnreadable, read_object, write_object

MAGIC = b"FACETMESH1\n"
MAX_HEADER_BYTES = 1024 * 1024  # the JSON line: names, sizes and the mesh's description


class CorruptStoreObject(Exception):
    """A store object that cannot be taken: unreadable, malformed, or not hashing to its name."""


@dataclass(frozen=True)
class StoredMesh:
    """One upload as the store keeps it."""

    hash: str
    name: str
    file_type: str | None
    data: bytes
    siblings: dict[str, bytes] = field(default_factory=dict)

    def encode(self) -> bytes:
        files = [["", len(self.data)], *([name, len(blob)] for name, blob in self.siblings.items())]
        header = {"name": self.name, "file_type": self.file_type, "files": files}
        line = json.dumps(header, separators=(",", ":")).encode() + b"\n"
        return b"".join([MAGIC, line, self.data, *self.siblings.values()])


def _decode(digest: str, blob: bytes) -> StoredMesh:
    """The StoredMesh in ``blob`` if it is well formed and hashes to ``digest``."""
    if not blob.startswith(MAGIC):
        raise CorruptStoreObject("it does not start with the store's format line")
    end = blob.find(b"\n", len(MAGIC), len(MAGIC) + MAX_HEADER_BYTES)
    if end < 0:
        raise CorruptStoreObject("its header line is missing or too long")
    try:
        header = json.loads(blob[len(MAGIC):end])
        files = [(str(name), int(size)) for name, size in header["files"]]
        name, file_type = str(header["name"]), header["file_type"]
    except (ValueError, TypeError, KeyError) as exc:
        raise CorruptStoreObject(f"its header is malformed ({type(exc).__name__})") from None
    body = memoryview(blob)[end + 1:]
    if not files or files[0][0] != "" or any(size < 0 for _, size in files) or \
            sum(size for _, size in files) != len(body):
        raise CorruptStoreObject("its sizes do not add up to its length (a torn or altered object)")
    parts, offset = [], 0
    for _, size in files:
        parts.append(bytes(body[offset:offset + size]))
        offset += size
    siblings = {sibling: blob for (sibling, _), blob in zip(files[1:], parts[1:], strict=True)}
    actual = content_digest(parts[0], siblings)
    if actual != digest:
        raise CorruptStoreObject(f"its bytes hash to {actual[:16]}..., not to its name")
    if file_type is not None and file_type not in FORMATS:
        raise CorruptStoreObject(f"its format {str(file_type)[:20]!r} is not one Facet reads")
    return StoredMesh(digest, name, file_type, parts[0], siblings)


class MeshStore:
    """``put`` and ``get`` by content hash under ``location`` (a folder or a URL prefix);
    ``max_bytes``: the largest object read back (the service's body limit and the header)."""

    def __init__(self, location: Location, max_bytes: int):
        self.location, self.max_bytes = location, max_bytes + MAX_HEADER_BYTES + len(MAGIC)

    def key(self, digest: str) -> str:
        return f"{digest[:2]}/{digest}.mesh"

    def _read(self, digest: str) -> bytes | None:
        """The object's bytes, None if there is none; CorruptStoreObject if it cannot be read."""
        try:
            if self.location.local:
                folder = os.path.join(self.location.url, digest[:2])
                if not os.path.lexists(os.path.join(folder, f"{digest}.mesh")):
                    return None
                return read_beside(Path(folder), f"{digest}.mesh", self.max_bytes)
            return read_object(self.location.child(self.key(digest)), self.max_bytes)
        except ObjectMissing:
            return None
        except (Unreadable, ObjectUnreadable) as exc:
            raise CorruptStoreObject(f"it cannot be read: {exc}") from None

    def get(self, digest: str) -> StoredMesh | None:
        """The upload of ``digest``, verified; None if the store has none; CorruptStoreObject."""
        blob = self._read(digest)
        return None if blob is None else _decode(digest, blob)

    def put(self, mesh: StoredMesh) -> bool:
        """Write ``mesh`` whole unless a good object of its hash is there; True if written."""
        try:
            if self.get(mesh.hash) is not None:
                return False
        except CorruptStoreObject:
            pass  # replaced below
        blob = mesh.encode()
        if self.location.local:
            os.makedirs(self.location.url, exist_ok=True)
            write_atomic_under(self.location.url, self.key(mesh.hash), blob)  # renamed whole, fsynced
        else:
            write_object(self.location.child(self.key(mesh.hash)), blob)  # one PUT
        return True
