"""Loading mesh files: format by extension or sniffed, prechecked (app/mesh/precheck.py), parsed
into a ``ParsedMesh`` (app/mesh/parsed.py) with the file's own materials, vertices merged, then
validated and normalised into a ``Mesh`` (app/mesh/model.py). docs/formats.md says, per format,
what of its materials is read and how it maps to the model.

Readers: binary STL by numpy (app/mesh/stl.py), OBJ+MTL (obj.py), PLY and OFF (plyoff.py), glTF and
GLB (gltf.py), 3MF (threemf.py); trimesh parses from bytes and only ever gets a resolver over bytes
read before parsing. Files a mesh names beside itself (an OBJ's MTL, a glTF's buffers): a path
source reads them from its own folder only (app/mesh/siblings.py); a bytes source gets them as
``siblings`` (the names the mesh uses -> bytes), or, with none, must be self-contained.
"""

from __future__ import annotations

import importlib
import logging
import os
import re
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path

import numpy as np

from app.common.errors import MeshError
from app.mesh.content_hash import content_digest
from app.mesh.gltf import read_gltf
from app.mesh.gltf_check import GltfParts
from app.mesh.model import Mesh, build_mesh, unit_normals, validate_arrays, validate_materials
from app.mesh.normals import group_rows
from app.mesh.obj import read_obj
from app.mesh.parsed import ParsedMesh
from app.mesh.plyoff import read_off, read_ply
from app.mesh.precheck import binary_stl_count, precheck
from app.mesh.scenes import NoExternalFiles, internals_report, join, load_scene, placed_geometry
from app.mesh.scenes import scene_arrays as scene_arrays
from app.mesh.scenes import stored_vertex_normals as stored_vertex_normals
from app.mesh.siblings import gather_explained
from app.mesh.stl import read_binary_stl
from app.mesh.threemf import read_3mf
from app.settings import CAD_FORMATS, FORMATS, MAX_TRIANGLES, TEXT_FORMATS

__all__ = ["internals_report", "load_bytes", "load_mesh", "scene_arrays", "stored_vertex_normals"]

log = logging.getLogger(__name__)
CAD_READER = "app.mesh.cad"  # STEP/IGES/BREP: imported on first use, so a plain render never loads it


def _file_type(value: str) -> str:
    t = str(value).strip().lower().lstrip(".")
    if t not in FORMATS:
        shown = t[:20] or "(none)"
        raise MeshError(f"unsupported mesh format '{shown}'; supported: {', '.join(FORMATS)}", 415)
    return t


def _sniff(data: bytes) -> str:
    if data[:4] == b"glTF":
        return "glb"
    if data[:4] == b"PK\x03\x04":
        if b"3dmodel" in (data[:1 << 16] + data[-(1 << 16):]).lower():
            return "3mf"
        raise MeshError("a ZIP archive that is not a 3MF package (it names no 3D model part)", 415)
    if binary_stl_count(data) is not None:
        return "stl"
    head = data[:1024].lstrip(b"\xef\xbb\xbf \t\r\n")
    if head[:5].lower() == b"solid":
        return "stl"
    if head[:3] == b"ply":
        return "ply"
    if re.match(rb"[A-Z]*OFF\b", head):
        return "off"
    if head[:1] == b"{" and b'"asset"' in data[:1 << 16]:
        return "gltf"
    if re.search(rb"(?m)^[ \t]*v[ \t]", data[:1 << 16]) and re.search(rb"(?m)^[ \t]*f[ \t]", data):
        return "obj"
    cad = importlib.import_module(CAD_READER).sniff(data)
    if cad is not None:
        return str(cad)
    names = ", ".join(FORMATS)
    raise MeshError(f"could not recognise the mesh format; name the file type ({names})", 415)


def _parse(data: bytes, ftype: str, max_triangles: int, checked: GltfParts | None,
           siblings: Mapping[str, bytes] | None, explained: Mapping[str, str]) -> ParsedMesh:
    """The file's triangles and materials, in its own units."""
    if ftype in CAD_FORMATS:
        parsed: ParsedMesh = importlib.import_module(CAD_READER).read_cad(data, ftype, max_triangles)
        return parsed
    payload = data
    if ftype in TEXT_FORMATS or (ftype == "stl" and binary_stl_count(data) is None):
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:  # trimesh would need charset_normalizer for this
            payload = data.decode("latin-1").encode("utf-8")
    count = binary_stl_count(data) if ftype == "stl" else None
    if count:  # the common thumbnail input: no trimesh import, no Python per triangle
        return read_binary_stl(data, count)
    if checked is not None:
        return read_gltf(checked, ftype == "glb", siblings, max_triangles)
    if ftype == "obj":
        return read_obj(payload, max_triangles, siblings, explained)
    if ftype == "ply":
        return read_ply(payload)
    if ftype == "off":
        return read_off(payload)
    if ftype == "3mf":
        return read_3mf(data, max_triangles)
    return join(placed_geometry(load_scene(payload, ftype, NoExternalFiles()), max_triangles))


def _unique_names(parsed: ParsedMesh) -> None:
    """Parts whose names repeat get " (2)", " (3)"... (a part is overridden by its name)."""
    seen: dict[str, int] = {}
    parts = []
    for part in parsed.parts:
        seen[part.name] = seen.get(part.name, 0) + 1
        parts.append(part if seen[part.name] == 1 else replace(part, name=f"{part.name} ({seen[part.name]})"))
    parsed.parts = tuple(parts)


def _mesh(parsed: ParsedMesh, name: str, max_triangles: int, digest: str) -> Mesh:
    v = np.asarray(parsed.vertices, dtype=np.float64)
    f = np.asarray(parsed.faces)
    validate_arrays(v, f, max_triangles)
    f = f.astype(np.int64, copy=False)
    n = unit_normals(parsed.normals, len(v))
    # merge duplicate vertices (STL stores none shared); with normals only equal position+normal.
    # Faces keep their order, so the part of each face and its corner colours stay aligned.
    first, inverse = group_rows(v if n is None else np.hstack([v, n]))
    if len(first) < len(v):
        v, f = v[first], inverse[f]
        n = None if n is None else n[first]
    _unique_names(parsed)
    materials = validate_materials(parsed.parts, parsed.face_parts, parsed.corner_colors, len(f))
    notes = tuple(dict.fromkeys(parsed.notes))
    return build_mesh(name, v, f, n, digest, materials, notes)


def _load(data: bytes, ftype: str, name: str, max_triangles: int, content_hash: str | None,
          siblings: Mapping[str, bytes] | None, explained: Mapping[str, str]) -> Mesh:
    if not data:
        raise MeshError("the mesh file is empty")
    checked = precheck(data, ftype, max_triangles, siblings)
    parsed = _parse(data, ftype, max_triangles, checked, siblings, explained)
    return _mesh(parsed, name, max_triangles, content_hash or content_digest(data, siblings))


def load_bytes(
    data: bytes, ftype: str, name: str, max_triangles: int = MAX_TRIANGLES, content_hash: str | None = None,
    *, siblings: Mapping[str, bytes] | None = None,
) -> Mesh:
    """Parse ``data`` of type ``ftype`` into a Mesh. ``content_hash``: the hash when the caller
    already computed it (the upload store, the batch reader; ``content_digest(data, siblings)``),
    so it is not hashed twice. ``siblings``: the files the mesh names, by the names it uses
    (None: the mesh must be self-contained, as uploads without further parts are)."""
    return _load(data, ftype, name, max_triangles, content_hash, siblings, {})


def load_mesh(
    source: bytes | str | os.PathLike[str],
    file_type: str | None = None,
    name: str | None = None,
    max_triangles: int = MAX_TRIANGLES,
    *,
    content_hash: str | None = None,
    siblings: Mapping[str, bytes] | None = None,
) -> Mesh:
    """Load a mesh from a path (type from the extension unless given) or from bytes (type given
    or sniffed); any failure raises MeshError.

    A path's OBJ reads its MTL files and a glTF its buffers from the file's own folder, by plain
    relative names only (app/mesh/siblings.py); an MTL that cannot be read is left out with a note
    in ``Mesh.notes`` (and a logged warning), a buffer that cannot is a MeshError. Bytes get those
    files as ``siblings`` (the names the mesh uses -> bytes); without, they must be self-contained.
    ``content_hash``: ``content_digest(data, siblings)`` (app/mesh/content_hash.py), when the
    caller has it already."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        if not data:
            raise MeshError("the mesh file is empty")
        ftype = _file_type(file_type) if file_type else _sniff(data)
        return load_bytes(data, ftype, name or "mesh", max_triangles, content_hash, siblings=siblings)
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        ftype = _file_type(file_type if file_type else path.suffix)
        data, found, explained = gather_explained(path, ftype)
        for warning in explained.values():
            log.warning("%s: %s", path.name, warning)
        return _load(data, ftype, name or path.stem, max_triangles, content_hash, found, explained)
    raise MeshError("a mesh source must be bytes or a file path")
