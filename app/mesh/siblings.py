"""The files a mesh names beside itself (an OBJ's MTL, a glTF's buffers), read safely from a local
folder, and the content hash of a mesh with them.

``gather(path)`` reads the mesh file and the files it names, from the mesh file's own folder only,
before any parser runs: a name must be a plain relative one (app/mesh/references.py), and its real
path (symbolic links resolved) must stay inside the folder; only regular files are read (a FIFO or
a device is not), up to a size limit. Nothing else is opened: of the images, only the base-colour
textures the mesh uses (an MTL's ``map_Kd``, a glTF's images). A bad or unreadable MTL or texture
is left out with a warning (the mesh loads without it); a bad or missing buffer is a ``MeshError``
naming the reason. ``content_digest`` hashes the mesh with what was gathered.

Bytes sources (HTTP uploads, the batch's workers) get the same files as ``siblings``, a mapping
from the name the mesh uses to the bytes (app/mesh/load.py); the parsers only ever see bytes.
"""

from __future__ import annotations

import hashlib
import os
import stat
from collections.abc import Callable, Mapping
from pathlib import Path

from app.common.errors import MeshError
from app.mesh import references
from app.mesh.gltf_check import glb_json, gltf_document
from app.mesh.gltf_textures import image_uris
from app.mesh.mtl import parse_mtl
from app.mesh.texture import texture_note

MAX_MTL_BYTES = 16 * 1024 * 1024  # one material file
MAX_BUFFER_BYTES = 4 * 1024 * 1024 * 1024  # one glTF buffer file (local files are trusted more)
MAX_TEXTURE_BYTES = 256 * 1024 * 1024  # one texture image file


class Unreadable(Exception):
    """A sibling that is not read, and why (one clause)."""


def content_digest(data: bytes, siblings: Mapping[str, bytes] | None = None) -> str:
    """sha256 hex of the mesh bytes and the sorted (name, bytes) of its siblings; with no siblings
    exactly ``sha256(data)``, the content hash of a self-contained file."""
    h = hashlib.sha256(data)
    for name in sorted(siblings or {}):
        blob, encoded = (siblings or {})[name], name.encode("utf-8", "surrogatepass")
        h.update(b"\0facet-sibling\0" + len(encoded).to_bytes(8, "little") + encoded)
        h.update(len(blob).to_bytes(8, "little"))
        h.update(blob)
    return h.hexdigest()


def _checked_target(folder: Path, name: str, limit: int) -> str:
    """The real path of ``name`` in ``folder``, judged before anything is opened: inside the
    folder, an existing regular file, within the size limit."""
    root = os.path.realpath(folder)
    target = os.path.realpath(os.path.join(root, name))
    if os.path.commonpath([root, target]) != root:
        raise Unreadable("its real path leaves the mesh's folder (a symbolic link)")
    try:
        info = os.stat(target)
    except FileNotFoundError:
        raise Unreadable("there is no such file in the mesh's folder") from None
    except OSError as exc:
        raise Unreadable(f"it cannot be looked at ({exc.strerror or exc})") from None
    if not stat.S_ISREG(info.st_mode):
        raise Unreadable("it is not a regular file")
    if info.st_size > limit:
        raise Unreadable(f"it has {info.st_size} bytes, more than the limit of {limit}")
    return target


def read_beside(folder: Path, name: str, limit: int) -> bytes:
    """The file ``name`` in ``folder`` (a name that passed ``references.problem``), or Unreadable:
    its real path must stay in the folder and be a regular file (both checked before it is opened,
    and the open follows no further link)."""
    target = _checked_target(folder, name, limit)
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | os.O_CLOEXEC
    try:
        fd = os.open(target, flags)
    except OSError as exc:
        raise Unreadable(f"it cannot be opened ({exc.strerror or exc})") from None
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise Unreadable("it is not a regular file")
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
    except OSError as exc:
        raise Unreadable(f"it cannot be read ({exc.strerror or exc})") from None
    finally:
        os.close(fd)


def mtl_note(name: str, reason: str) -> str:
    return f"the material file {name[:80]!r} is not read: {reason}"


def _gather_files(folder: Path, names: list[str], limit: int, note: Callable[[str, str], str],
                  found: dict[str, bytes], skipped: dict[str, str]) -> None:
    """The files ``names`` beside the mesh into ``found``; those not read into ``skipped`` as
    ``note(name, reason)``."""
    for name in dict.fromkeys(names):
        reason = references.problem(name)
        try:
            if reason is not None:
                raise Unreadable(reason)
            found[name] = read_beside(folder, name, limit)
        except Unreadable as exc:
            skipped[name] = note(name, str(exc))


def _gather_mtl(folder: Path, data: bytes) -> tuple[dict[str, bytes], dict[str, str]]:
    """The MTL files and the ``map_Kd`` images they name."""
    found: dict[str, bytes] = {}
    skipped: dict[str, str] = {}
    exists = lambda name: references.problem(name) is None and (folder / name).is_file()  # noqa: E731
    _gather_files(folder, references.mtllib_names(data, exists), MAX_MTL_BYTES, mtl_note, found, skipped)
    maps = [entry.diffuse_map.name for blob in list(found.values())
            for entry in parse_mtl(references.decode_text(blob))[0].values() if entry.diffuse_map is not None]
    _gather_files(folder, maps, MAX_TEXTURE_BYTES, texture_note, found, skipped)
    return found, skipped


def _gather_gltf(folder: Path, data: bytes, binary: bool) -> tuple[dict[str, bytes], dict[str, str]]:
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
            found[uri] = read_beside(folder, references.uri_name(uri), MAX_BUFFER_BYTES)
        except Unreadable as exc:
            raise MeshError(f"glTF buffer {i} refers to an external file ({shown}) that is not read: "
                            f"{exc}") from None
    images = [references.uri_name(uri) for uri in image_uris(document)]
    _gather_files(folder, images, MAX_TEXTURE_BYTES, texture_note, found, skipped)
    return found, skipped


def gather_explained(
    path: str | os.PathLike[str], ftype: str
) -> tuple[bytes, dict[str, bytes], dict[str, str]]:
    """``gather`` with the warnings keyed by the name they are about (for the loader's notes)."""
    path = Path(path)
    try:
        data = path.read_bytes()  # read it ourselves: the parsers get bytes, never the directory
    except OSError as exc:
        raise MeshError(f"cannot read the mesh file '{path.name}': {exc.strerror or exc}") from exc
    if ftype == "obj":
        found, skipped = _gather_mtl(path.parent, data)
        return data, found, skipped
    if ftype in ("gltf", "glb") and data:
        return (data, *_gather_gltf(path.parent, data, ftype == "glb"))
    return data, {}, {}


def gather(path: str | os.PathLike[str]) -> tuple[bytes, dict[str, bytes], list[str]]:
    """The mesh file's bytes, the files it names beside itself (by the names it uses) and warnings
    about those left out. For callers that read a local file and load it elsewhere:
    ``load_mesh(data, file_type, siblings=siblings, content_hash=content_digest(data, siblings))``.
    The type is the file's extension; MeshError for an unreadable mesh or a bad glTF buffer."""
    ftype = Path(path).suffix.lower().lstrip(".")
    data, found, skipped = gather_explained(path, ftype)
    return data, found, list(skipped.values())
