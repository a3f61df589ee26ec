"""The one interface of the batch and the service to their files, local or remote: read a mesh
source with its siblings, list a prefix, write an output whole, read an output back.

Local paths go to the ``os``-level code that holds the local rules (app/mesh/siblings.py,
app/common/files.py); remote URLs to fsspec (app/storage/objects.py) under the same rules: the
size judged before reading, only regular objects read, siblings from the object's own prefix by
names that pass the sibling rules (no '..', no absolute names, no schemes).
"""

from __future__ import annotations

from collections.abc import Iterator

from app.common.errors import MeshError
from app.common.files import DEFAULT_MODE, UnsafeOutput, write_atomic_under
from app.mesh.siblings import MAX_MESH_BYTES, SiblingReader, Unreadable, gather, siblings_of
from app.storage.location import Location
from app.storage.objects import ObjectUnreadable, exists, read_object, walk_objects, write_object

Gathered = tuple[bytes, dict[str, bytes], list[str]]  # the mesh, its siblings by name, notes


def _sibling_reader(folder: Location) -> SiblingReader:
    def read(name: str, limit: int) -> bytes:
        try:
            return read_object(folder.child(name), limit)
        except ObjectUnreadable as exc:
            raise Unreadable(str(exc) or "it cannot be read") from None

    return read


def gather_source(source: Location, root: str | None = None, limit: int = MAX_MESH_BYTES,
                  listed_size: int | None = None) -> Gathered:
    """The mesh at ``source`` and the files it names beside itself, with notes on those left out
    (app/mesh/siblings.py's ``gather``: MeshError for an unreadable mesh or glTF buffer). Local:
    ``root`` is the folder walked, which the real path must stay inside. Remote: ``listed_size``
    is the size the listing gave (``objects.read_object``)."""
    if source.local:
        return gather(source.url, root)
    try:
        data = read_object(source, limit, listed_size)
    except ObjectUnreadable as exc:
        raise MeshError(f"cannot read the mesh file '{source.name}': {exc}") from None
    folder = source.parent()
    ftype = source.name.rpartition(".")[2].lower() if "." in source.name else ""
    found, skipped = siblings_of(
        data, ftype, _sibling_reader(folder), lambda name: exists(folder.child(name))
    )
    return data, found, list(skipped.values())


def list_prefix(top: Location) -> Iterator[tuple[str, int]]:
    """(relative key, size) of every object under a remote prefix, in name order."""
    return walk_objects(top)


def check_output_name(rel: str) -> None:
    """An output key must stay under its prefix: no empty, '.' or '..' step (UnsafeOutput)."""
    if rel.startswith("/") or any(part in ("", ".", "..") for part in rel.split("/")):
        raise UnsafeOutput(22, f"the output path {rel[:120]!r} has an empty, '.' or '..' step")


def write_output(outdir: Location, rel: str, data: bytes, mode: int = DEFAULT_MODE) -> None:
    """``outdir/rel`` written whole: on a file system atomically by a rename under ``outdir``
    through no symbolic link, not yet durable (the manifest syncs a group: app/batch/manifest.py);
    on an object store one PUT, durable when it returns."""
    if outdir.local:
        write_atomic_under(outdir.url, rel, data, mode, durable=False)
        return
    check_output_name(rel)
    write_object(outdir.child(rel), data)


def read_output(outdir: Location, rel: str, limit: int) -> bytes | None:
    """The bytes of the remote output ``outdir/rel`` if it is an object of at most ``limit``
    bytes, else None (resuming checks a PNG this way)."""
    try:
        check_output_name(rel)
        return read_object(outdir.child(rel), limit)
    except (ObjectUnreadable, UnsafeOutput):
        return None
