"""A ``.zip`` archive read like a folder (docs/formats.md, "Archives"): its mesh entries, and for
one of them the mesh and the files it names (an OBJ's MTL, a glTF's buffers, and whatever else
the sibling gatherer reads), read from the entry's own folder inside the archive through the same
gatherer as a folder on disk (``siblings.gather_from``), never extracted to disk.

Under the bounds of Facet's one ZIP reader (app/mesh/archive.py). A mesh entry is a file whose
extension is a mesh format (a ``.3mf`` inside is a nested archive, refused); ``__MACOSX/`` and
hidden entries (a segment starting with ``.``) are left out. An entry whose bytes start like a
ZIP is a nested archive too, whatever its name. The mesh's content hash is that of what was read
(``facet/mesh-v2``: the mesh bytes, then each sibling's name and bytes), so an archive and the same
files in a folder share one hash (and so one ETag) and the entry's place in the archive is not
part of it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import PurePosixPath

from app.common.errors import MeshError
from app.mesh.archive import SafeZip, shown
from app.mesh.siblings import MAX_MESH_BYTES, Unreadable, gather_from, read_mesh_file
from app.settings import ARCHIVE_MAX_TOTAL_BYTES, FORMATS

ENTRY_FORMATS = tuple(kind for kind in FORMATS if kind != "3mf")  # a 3MF is itself an archive
MAX_LISTED = 20  # entries named in an error message
ZIP_MAGIC = b"PK\x03\x04"


@dataclass(frozen=True)
class ArchiveMesh:
    """One mesh entry as read: its name in the archive, type, bytes, the siblings it names (by
    the names it uses) and the notes about those left out (keyed by name)."""

    entry: str
    file_type: str
    data: bytes
    siblings: dict[str, bytes] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)

    @property
    def stem(self) -> str:
        return PurePosixPath(self.entry).stem or "mesh"


class ArchiveFolder:
    """One folder of an archive as a ``SiblingFolder``: names resolve under ``base``."""

    def __init__(self, archive: SafeZip, base: str):
        self.archive, self.base = archive, base

    def has(self, name: str) -> bool:
        return f"{self.base}{name}".lower() in self.archive.entries

    def read(self, name: str, limit: int) -> bytes:
        info = self.archive.entries.get(f"{self.base}{name}".lower())
        if info is None or info.is_dir():
            raise Unreadable("there is no such file in the archive")
        return not_nested(self.archive, info.filename, self.archive.read_bytes(info, limit))


def not_nested(archive: SafeZip, entry: str, data: bytes) -> bytes:
    if data.startswith(ZIP_MAGIC):
        raise MeshError(f"{archive.what} entry {shown(entry)} is itself a ZIP archive; nested archives "
                        "are refused")
    return data


def looks_like_archive(data: bytes) -> bool:
    """A ZIP that is not a 3MF package (whose directory names its 3D model part)."""
    return data.startswith(ZIP_MAGIC) and b"3dmodel" not in (data[:1 << 16] + data[-(1 << 16):]).lower()


def mesh_entries(archive: SafeZip) -> list[str]:
    """The names of the archive's mesh files, in archive order."""
    names = []
    for info in archive.files():
        path = PurePosixPath(info.filename)
        hidden = path.parts[0] == "__MACOSX" or any(part.startswith(".") for part in path.parts)
        if not hidden and path.suffix.lower().lstrip(".") in ENTRY_FORMATS:
            names.append(info.filename)
    return names


def _listed(names: list[str]) -> str:
    more = f" and {len(names) - MAX_LISTED} more" if len(names) > MAX_LISTED else ""
    return ", ".join(shown(name) for name in names[:MAX_LISTED]) + more


def choose_entry(names: list[str], entry: str | None) -> str:
    """``entry`` if it is one of the mesh entries ``names``; with none given, the only one. 422
    naming the field ``entry`` and listing the meshes otherwise."""
    if not names:
        raise MeshError(f"the archive holds no mesh file (none named .{', .'.join(ENTRY_FORMATS)})",
                        422, "entry")
    if entry is None:
        if len(names) == 1:
            return names[0]
        raise MeshError(f"entry: the archive holds {len(names)} meshes; name one of {_listed(names)}",
                        422, "entry")
    if entry not in names:
        raise MeshError(f"entry: {shown(entry)} is not a mesh in the archive; it holds {_listed(names)}",
                        422, "entry")
    return entry


def open_archive(data: bytes, max_total: int = ARCHIVE_MAX_TOTAL_BYTES) -> SafeZip:
    return SafeZip(data, "the archive", max_total)


def read_entry(archive: SafeZip, entry: str, mesh_limit: int = MAX_MESH_BYTES) -> ArchiveMesh:
    """The mesh entry ``entry`` (one of ``mesh_entries``) and the files it names."""
    info = archive.entries[entry.lower()]
    data = not_nested(archive, entry, archive.read_bytes(info, mesh_limit))
    file_type = PurePosixPath(entry).suffix.lower().lstrip(".")
    folder = entry.rpartition("/")[0]
    found, notes = gather_from(ArchiveFolder(archive, f"{folder}/" if folder else ""), data, file_type)
    return ArchiveMesh(entry, file_type, data, found, notes)


def read_archive_entry(path: str | os.PathLike[str], root: str | os.PathLike[str] | None, entry: str
                       ) -> ArchiveMesh:
    """The mesh ``entry`` of the archive file ``path`` (read as a mesh file is: ``read_mesh_file``
    with the folder ``root`` a batch walked), with its siblings."""
    return read_entry(open_archive(read_mesh_file(path, root)[1]), entry)


def archive_mesh(data: bytes, entry: str | None = None, max_total: int = ARCHIVE_MAX_TOTAL_BYTES,
                 mesh_limit: int = MAX_MESH_BYTES) -> ArchiveMesh:
    """The mesh ``entry`` of the archive ``data`` (default: its only mesh) with its siblings."""
    archive = open_archive(data, max_total)
    return read_entry(archive, choose_entry(mesh_entries(archive), entry), mesh_limit)
