"""The mesh of a multipart upload: the ``mesh`` file part, and either the extra file parts it
names or, for a ``.zip``, the archive read like a folder (app/mesh/archive_folder.py). Nothing is
ever opened by name and nothing sent is silently dropped.

Extra parts are matched to the names the mesh refers to (an OBJ's ``mtllib``, a glTF's buffer
URIs, and whatever else the sibling gatherer reads, ``siblings.gather_from``) by the part's field
name OR its file name: ``-F mtl=@model.mtl`` is the MTL the OBJ names ``model.mtl``. A part the
mesh does not refer to is a 422 naming it. An archive carries its own files: extra parts beside a
``.zip`` are a 422; ``entry`` (a form field or a query parameter) names its mesh (default: the
only one; several without ``entry``: a 422 listing them).
"""

from __future__ import annotations

import asyncio
from io import BytesIO
from typing import Any

from fastapi import Request
from starlette.datastructures import UploadFile

from app.common.errors import FacetError
from app.mesh.archive_folder import archive_mesh, looks_like_archive
from app.mesh.load import sniff_format
from app.mesh.references import uri_name
from app.mesh.siblings import Unreadable, gather_from
from app.service.state import ResolvedMesh, Service
from app.settings import ARCHIVE_FORMATS, ARCHIVE_UPLOAD_MAX_TOTAL_BYTES, FORMATS

MAX_NAMES_LISTED = 10


class GivenParts:
    """An upload's extra file parts as a ``SiblingFolder``: a name the mesh asks for is the part
    whose field name or file name it is; which parts were taken, and the names asked, are kept."""

    def __init__(self, parts: dict[str, UploadFile], blobs: dict[str, bytes]):
        self.blobs = blobs
        self.asked: list[str] = []  # names the mesh asked for, in order
        self.taken: set[str] = set()  # keys of the parts given to it
        self.by_name: dict[str, str] = {}
        for key, part in parts.items():
            self.by_name.setdefault(key, key)
            self.by_name.setdefault(uri_name(key), key)  # a part named by a glTF URI as written (%20)
            if part.filename:
                self.by_name.setdefault(part.filename.replace("\\", "/").rsplit("/", 1)[-1], key)

    def has(self, name: str) -> bool:
        return name in self.by_name

    def read(self, name: str, limit: int) -> bytes:
        self.asked.append(name)
        key = self.by_name.get(name)
        if key is None:
            raise Unreadable("no part of the upload is named so (by field name or file name)")
        if len(self.blobs[key]) > limit:
            raise Unreadable(f"it has {len(self.blobs[key])} bytes, more than the limit of {limit}")
        self.taken.add(key)
        return self.blobs[key]

    def unreferenced(self, parts: dict[str, UploadFile]) -> FacetError | None:
        """A 422 naming the first part the mesh does not refer to, None if every part was taken."""
        left = sorted(set(self.blobs) - self.taken)
        if not left:
            return None
        key, filename = left[0], parts[left[0]].filename
        given = f"part '{key[:40]}'" + (f" (file {filename[:60]!r})" if filename else "")
        names = list(dict.fromkeys(self.asked))[:MAX_NAMES_LISTED]
        asked = ", ".join(repr(name[:60]) for name in names) or "no other file"
        return FacetError(f"{given}: the mesh does not refer to it; it refers to {asked}", 422, key[:40])


def _kind(part: UploadFile, data: bytes, given: str | None) -> str:
    """The upload's type: ``format``, else the file name's extension, else sniffed."""
    filename = (part.filename or "").replace("\\", "/").rsplit("/", 1)[-1]
    stem, dot, ext = filename.rpartition(".")
    kind = (given or (ext if dot and stem else "")).strip().lower().lstrip(".")
    if kind in ARCHIVE_FORMATS or kind in FORMATS:
        return kind
    if kind:
        raise FacetError(f"mesh: unsupported format '{kind[:20]}'; supported: "
                         f"{', '.join((*FORMATS, *ARCHIVE_FORMATS))}", 415, "mesh")
    return "zip" if looks_like_archive(data) else sniff_format(data)


async def _from_archive(service: Service, data: bytes, entry: str | None, extras: dict[str, UploadFile]
                        ) -> ResolvedMesh:
    if extras:
        key = min(extras)
        raise FacetError(f"part '{key[:40]}': an archive carries its own files; put it inside the .zip",
                         422, key[:40])
    found = await asyncio.to_thread(archive_mesh, data, entry, ARCHIVE_UPLOAD_MAX_TOTAL_BYTES)
    part = UploadFile(BytesIO(found.data), filename=found.entry.rsplit("/", 1)[-1])
    return await service.upload(part, found.file_type, found.siblings)


async def uploaded_mesh(request: Request, service: Service, form: Any, fields: set[str]) -> ResolvedMesh:
    """The ``mesh`` file part with the extra file parts it names, or the mesh of a ``.zip``;
    any other non-file field (outside ``fields``) is an error."""
    part = form.get("mesh")
    if not isinstance(part, UploadFile):
        raise FacetError("mesh: a mesh file part is required", 422, "mesh")
    extras: dict[str, UploadFile] = {}
    for key in set(form.keys()) - fields - {"mesh", "entry", "format"}:
        if not isinstance(form[key], UploadFile):
            raise FacetError(f"unknown form field '{key[:40]}'", 422, key[:40])
        extras[key] = form[key]
    given, entry = form.get("format"), form.get("entry", request.query_params.get("entry"))
    if entry is not None and not isinstance(entry, str):
        raise FacetError("entry: expected the name of a mesh in the archive", 422, "entry")
    data = await part.read()
    if not data:
        raise FacetError("mesh: the file is empty", 422, "mesh")
    kind = _kind(part, data, given if isinstance(given, str) else None)
    if kind in ARCHIVE_FORMATS:
        return await _from_archive(service, data, entry, extras)
    if entry is not None:
        raise FacetError("entry: only an archive (.zip) has entries", 422, "entry")
    siblings: dict[str, bytes] | None = None
    if extras:
        folder = GivenParts(extras, {key: await extras[key].read() for key in extras})
        siblings, _notes = await asyncio.to_thread(gather_from, folder, data, kind)
        problem = folder.unreferenced(extras)
        if problem is not None:
            raise problem
    await part.seek(0)
    return await service.upload(part, kind, siblings)
