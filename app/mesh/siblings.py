"""A local mesh file and the files it names beside itself (an OBJ's MTL, a glTF's buffers), read
safely from its folder.

``gather(path)`` reads the mesh file and the files it names, from the mesh file's own folder only,
before any parser runs: a name must be a plain relative one (app/mesh/references.py), and its real
path (symbolic links resolved) must stay inside the folder; only regular files are read (a FIFO or
a device is not), up to a size limit. Nothing else is opened: of the images, only the base-colour
textures the mesh uses (an MTL's ``map_Kd``, a glTF's images). A bad or unreadable MTL or texture
is left out with a warning (the mesh loads without it); a bad or missing buffer is a ``MeshError``
naming the reason. The mesh file itself is read the same way (``read_mesh_file``: a regular file
within ``MAX_MESH_BYTES``, opened with ``O_NOFOLLOW | O_NONBLOCK``, inside the folder a batch
walked). ``app.mesh.content_hash.content_digest`` hashes the mesh with what was gathered.

Every source of siblings is a ``SiblingFolder`` (``has``, ``read``) read by the one gatherer
``gather_from``: a folder on disk (``LocalFolder``), a folder of a .zip (app/mesh/archive_folder.py)
or the extra parts of an upload (app/service/uploads.py).

Bytes sources (HTTP uploads, the batch's workers) get the same files as ``siblings``, a mapping
from the name the mesh uses to the bytes (app/mesh/load.py); the parsers only ever see bytes.
"""

from __future__ import annotations

import os
import stat
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from app.common.errors import MeshError
from app.mesh import references
from app.mesh.gltf_check import glb_json, gltf_document
from app.mesh.gltf_textures import image_uris
from app.mesh.mtl import parse_mtl
from app.mesh.texture import texture_note

MAX_MTL_BYTES = 16 * 1024 * 1024  # one material file
MAX_BUFFER_BYTES = 4 * 1024 * 1024 * 1024  # one glTF buffer file (local files are trusted more)
MAX_MESH_BYTES = 2 * 1024 * 1024 * 1024  # one local mesh file (a batch source, a path given to load_mesh)
MAX_TEXTURE_BYTES = 256 * 1024 * 1024  # one texture image file


class Unreadable(Exception):
    """A sibling that is not read, and why (one clause)."""


def judged(root: str, target: str, limit: int, where: str = "the mesh's folder") -> str:
    """``target`` (a real path) if it may be opened, judged before anything is: inside the real
    folder ``root``, an existing regular file, within the size limit; Unreadable otherwise."""
    if os.path.commonpath([root, target]) != root:
        raise Unreadable(f"its real path leaves {where} (a symbolic link)")
    try:
        info = os.stat(target)
    except FileNotFoundError:
        raise Unreadable(f"there is no such file in {where}") from None
    except OSError as exc:
        raise Unreadable(f"it cannot be looked at ({exc.strerror or exc})") from None
    if not stat.S_ISREG(info.st_mode):
        raise Unreadable("it is not a regular file")
    if info.st_size > limit:
        raise Unreadable(f"it has {info.st_size} bytes, more than the limit of {limit}")
    return target


def _opened_path(fd: int) -> str | None:
    """The real path of the file ``fd`` is open on (Linux ``/proc/self/fd``), None where unknown."""
    try:
        return os.readlink(f"/proc/self/fd/{fd}")
    except OSError:
        return None


def _read_limited(fd: int, limit: int) -> bytes:
    chunks, size = [], 0
    while size <= limit:
        chunk = os.read(fd, min(1 << 24, limit + 1 - size))
        if not chunk:
            break
        chunks.append(chunk)
        size += len(chunk)
    if size > limit:
        raise Unreadable(f"it grew past the limit of {limit} bytes while read")
    return b"".join(chunks)


def open_inside(root: str, target: str, limit: int) -> int:
    """An fd on ``target`` (a real path, judged inside the real folder ``root``), opened with
    ``O_NOFOLLOW | O_NONBLOCK`` (a link swapped in at the last step is not followed, a FIFO does
    not block); Unreadable unless the opened file is a regular file within ``limit`` bytes whose
    path (where the kernel tells it) is still inside ``root``: so a folder swapped for a link
    between the check and the open is caught on the file actually opened."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | os.O_CLOEXEC
    try:
        fd = os.open(target, flags)
    except OSError as exc:
        raise Unreadable(f"it cannot be opened ({exc.strerror or exc})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise Unreadable("it is not a regular file")
        if info.st_size > limit:
            raise Unreadable(f"it has {info.st_size} bytes, more than the limit of {limit}")
        opened = _opened_path(fd)
        if opened is not None and os.path.commonpath([root, opened]) != root:
            raise Unreadable("its real path left the folder while it was opened (a symbolic link)")
        return fd
    except BaseException:
        os.close(fd)
        raise


def read_inside(root: str, target: str, limit: int) -> bytes:
    """The bytes of ``target`` opened by ``open_inside``, at most ``limit``; Unreadable otherwise."""
    fd = open_inside(root, target, limit)
    try:
        return _read_limited(fd, limit)
    except OSError as exc:
        raise Unreadable(f"it cannot be read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)


def read_beside(folder: Path, name: str, limit: int) -> bytes:
    """The file ``name`` in ``folder`` (a name that passed ``references.problem``), or Unreadable:
    its real path must stay in the folder and be a regular file (checked before it is opened, and
    again on the file opened, ``open_inside``)."""
    root = os.path.realpath(folder)
    return read_inside(root, judged(root, os.path.realpath(os.path.join(root, name)), limit), limit)


def mtl_note(name: str, reason: str) -> str:
    return f"the material file {name[:80]!r} is not read: {reason}"


SiblingReader = Callable[[str, int], bytes]  # a sibling's bytes by the name the mesh uses, at most limit


def _gather_files(names: list[str], limit: int, note: Callable[[str, str], str], read: SiblingReader,
                  found: dict[str, bytes], skipped: dict[str, str]) -> None:
    """The files ``names`` beside the mesh into ``found`` (each name judged by the sibling rules
    before ``read`` is asked for it); those not read into ``skipped`` as ``note(name, reason)``."""
    for name in dict.fromkeys(names):
        reason = references.problem(name)
        try:
            if reason is not None:
                raise Unreadable(reason)
            found[name] = read(name, limit)
        except Unreadable as exc:
            skipped[name] = note(name, str(exc))


def _gather_mtl(
    data: bytes, read: SiblingReader, exists: Callable[[str], bool]
) -> tuple[dict[str, bytes], dict[str, str]]:
    """The MTL files and the ``map_Kd`` images they name."""
    found: dict[str, bytes] = {}
    skipped: dict[str, str] = {}
    named = references.mtllib_names(data, lambda name: references.problem(name) is None and exists(name))
    _gather_files(named, MAX_MTL_BYTES, mtl_note, read, found, skipped)
    maps = [entry.diffuse_map.name for blob in list(found.values())
            for entry in parse_mtl(references.decode_text(blob))[0].values() if entry.diffuse_map is not None]
    _gather_files(maps, MAX_TEXTURE_BYTES, texture_note, read, found, skipped)
    return found, skipped


def _gather_gltf(data: bytes, binary: bool, read: SiblingReader) -> tuple[dict[str, bytes], dict[str, str]]:
    """The buffers (each one a MeshError if it cannot be read) and the image files."""
    document = gltf_document(glb_json(data) if binary else data, binary)
    found: dict[str, bytes] = {}
    skipped: dict[str, str] = {}
    for i, uri in references.buffer_uris(document):
        shown = repr(uri[:80])
        reason = references.uri_problem(uri)
        try:
            if reason is not None:
                raise Unreadable(reason)
            found[uri] = read(references.uri_name(uri), MAX_BUFFER_BYTES)
        except Unreadable as exc:
            raise MeshError(f"glTF buffer {i} refers to an external file ({shown}) that is not read: "
                            f"{exc}") from None
    images = [references.uri_name(uri) for uri in image_uris(document)]
    _gather_files(images, MAX_TEXTURE_BYTES, texture_note, read, found, skipped)
    return found, skipped


def siblings_of(
    data: bytes, ftype: str, read: SiblingReader, exists: Callable[[str], bool]
) -> tuple[dict[str, bytes], dict[str, str]]:
    """The files a mesh of type ``ftype`` names beside itself (an OBJ's MTLs and their ``map_Kd``
    images, a glTF's buffers and images), each name judged by the sibling rules
    (app/mesh/references.py: no '..', no absolute names, no schemes) before ``read`` (Unreadable if
    it cannot be) is asked for it; and the files left out, with why. A folder on disk and a prefix
    of an object store (app/storage) share this."""
    if ftype == "obj":
        return _gather_mtl(data, read, exists)
    if ftype in ("gltf", "glb") and data:
        return _gather_gltf(data, ftype == "glb", read)
    found: dict[str, bytes] = {}
    skipped: dict[str, str] = {}
    if ftype == "ply":  # its header's comment TextureFile
        names = references.ply_texture_names(data)
        _gather_files(names, MAX_TEXTURE_BYTES, texture_note, read, found, skipped)
    return found, skipped


class SiblingFolder(Protocol):
    """Where a mesh's siblings are read from, by the names the mesh uses (already judged by
    ``references.problem``): a folder on disk, an archive's folder (app/mesh/archive_folder.py)
    or an upload's parts (app/service/uploads.py). ``read`` raises Unreadable with the reason."""

    def has(self, name: str) -> bool: ...

    def read(self, name: str, limit: int) -> bytes: ...


class LocalFolder:
    """A folder on disk as a source of siblings (``SiblingFolder``): ``read_beside``'s rules."""

    def __init__(self, folder: Path):
        self.folder = folder

    def has(self, name: str) -> bool:
        return (self.folder / name).is_file()

    def read(self, name: str, limit: int) -> bytes:
        return read_beside(self.folder, name, limit)


def gather_from(folder: SiblingFolder, data: bytes, ftype: str) -> tuple[dict[str, bytes], dict[str, str]]:
    """``siblings_of`` read from ``folder`` (the one gatherer of every source), with the notes of
    the files left out (keyed by name)."""
    return siblings_of(data, ftype, folder.read, folder.has)


def _mesh_unreadable(path: str | os.PathLike[str], exc: Unreadable) -> MeshError:
    return MeshError(f"cannot read the mesh file '{Path(path).name}': {exc}")


def _mesh_target(
    path: str | os.PathLike[str], root: str | os.PathLike[str] | None, limit: int
) -> tuple[str, str]:
    """(real root, real path) of a mesh file judged by ``judged``: a regular file of at most
    ``limit`` bytes whose real path is inside ``root`` (the folder a batch walked; default the
    real folder of the file itself, so a link named directly is followed)."""
    real = os.path.realpath(path)
    top = os.path.realpath(root) if root is not None else os.path.dirname(real)
    try:
        return top, judged(top, real, limit, "its folder" if root is None else "the folder walked")
    except Unreadable as exc:
        raise _mesh_unreadable(path, exc) from None


def open_mesh_file(path: str | os.PathLike[str], root: str | os.PathLike[str] | None = None,
                   limit: int = MAX_MESH_BYTES) -> int:
    """An fd on a mesh file, opened like a sibling (``open_inside``) once ``_mesh_target`` judged
    it; MeshError naming the file and the reason otherwise (a FIFO, a device, a link out of
    ``root``, a file too large)."""
    top, real = _mesh_target(path, root, limit)
    try:
        return open_inside(top, real, limit)
    except Unreadable as exc:
        raise _mesh_unreadable(path, exc) from None


def read_mesh_file(path: str | os.PathLike[str], root: str | os.PathLike[str] | None = None,
                   limit: int = MAX_MESH_BYTES) -> tuple[str, bytes]:
    """(real path, bytes) of the file ``open_mesh_file`` would open."""
    top, real = _mesh_target(path, root, limit)
    try:
        return real, read_inside(top, real, limit)
    except Unreadable as exc:
        raise _mesh_unreadable(path, exc) from None


def gather_explained(
    path: str | os.PathLike[str], ftype: str, root: str | os.PathLike[str] | None = None
) -> tuple[bytes, dict[str, bytes], dict[str, str]]:
    """``gather`` with the warnings keyed by the name they are about (for the loader's notes)."""
    real, data = read_mesh_file(path, root)  # read it ourselves: the parsers get bytes, never the folder
    folder = Path(real).parent  # a link's siblings are the ones beside the file it names
    found, skipped = siblings_of(
        data, ftype, lambda name, limit: read_beside(folder, name, limit),
        lambda name: (folder / name).is_file(),
    )
    return data, found, skipped


def gather(
    path: str | os.PathLike[str], root: str | os.PathLike[str] | None = None
) -> tuple[bytes, dict[str, bytes], list[str]]:
    """The mesh file's bytes, the files it names beside itself (by the names it uses) and warnings
    about those left out. For callers that read a local file and load it elsewhere:
    ``load_mesh(data, file_type, siblings=siblings, content_hash=content_digest(data, siblings))``.
    The type is the file's extension; ``root``: as ``read_mesh_file``. MeshError for an unreadable
    mesh or a bad glTF buffer."""
    ftype = Path(path).suffix.lower().lstrip(".")
    data, found, skipped = gather_explained(path, ftype, root)
    return data, found, list(skipped.values())
