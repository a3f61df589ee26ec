"""PLY and OFF with their colours (app/mesh/colors.py: sRGB, integers / 255, floats as they are).

PLY (trimesh's PLY reader, from bytes): ``red``, ``green``, ``blue`` per vertex give corner
colours; per face, the face's colour on its three corners. With both, the vertex colours are used.
Alpha and PLY ``material`` elements are not read. A ``comment TextureFile NAME`` in the header
(MeshLab's and VCG's convention; the name is the rest of the line, inner spaces kept) is the base-
colour texture of every face, read like an MTL's ``map_Kd`` (a sibling file, REPEAT), with texture
coordinates per corner from the face list ``texcoord`` (MeshLab; triangles only) or per vertex from
``s t``, ``u v`` or ``texture_u texture_v``; their origin is the image's bottom-left, as OBJ's (v is
flipped into glTF's top-left). Without coordinates, or with a polygon ``texcoord``, it is noted.

OFF (read here as trimesh reads it, plus colours): a ``C`` in the header keyword (COFF, CNOFF)
means an RGBA after each vertex's coordinates (and normal, with ``N``); a face line may end with a
colour, "r g b [a]". Colour tokens that are all integers are 0–255 (where any exceeds 1), others
0–1 floats; a single colour-map index is not read (noted). Vertex colours win over face colours.

Polygons are triangulated as trimesh does (``triangulated``); each triangle keeps its polygon's
face colour.
"""

from __future__ import annotations

import io
import re
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from app.common.errors import MeshError
from app.mesh import references
from app.mesh.colors import color_parts, srgb_to_linear, unit_colors
from app.mesh.mtl import TextureMap
from app.mesh.obj import map_texture
from app.mesh.parsed import FileMaterial, ParsedMesh
from app.mesh.scenes import parser_errors
from app.mesh.texture import Texture

_NOT_INTEGER = re.compile(r"[.eEnN]")
_VERTEX_UV = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"))


def triangulated(faces: object) -> tuple[np.ndarray, np.ndarray]:
    """Polygons as trimesh triangulates them, and the polygon each triangle comes from: the same
    triangulation of the polygons' corners numbered polygon * k + corner."""
    from trimesh.geometry import triangulate_quads

    if isinstance(faces, np.ndarray) and faces.dtype != object and faces.ndim == 2:
        k = max(faces.shape[1], 1)
        encoded: object = np.arange(len(faces))[:, None] * k + np.arange(k)
        if faces.shape[1] == 3:
            return faces.astype(np.int64), np.arange(len(faces))
    else:
        lists = [np.asarray(f, dtype=np.int64).reshape(-1) for f in faces]  # type: ignore[attr-defined]
        k = max([len(f) for f in lists] + [1])
        faces = lists
        encoded = [np.arange(len(f)) + i * k for i, f in enumerate(lists)]
    tri = np.asarray(triangulate_quads(faces), dtype=np.int64).reshape(-1, 3)
    source = np.asarray(triangulate_quads(encoded), dtype=np.int64).reshape(-1, 3)[:, 0] // k
    return tri, source


def _apply_colors(mesh: ParsedMesh, vertex: np.ndarray | None, face: np.ndarray | None,
                  source: np.ndarray | None) -> None:
    """Vertex colours (V, 3) or per-polygon colours (P, 3), linear, as corner colours."""
    if vertex is not None and len(vertex) == len(mesh.vertices):
        color_parts(mesh, vertex[mesh.faces])
    elif face is not None and source is not None and (len(source) == 0 or source.max() < len(face)):
        color_parts(mesh, np.repeat(face[source][:, None, :], 3, axis=1))


# ------------------------------------------------------------------------------------------ PLY


def _ply_lists(kwargs: dict[str, object]) -> object:
    """The polygons of a PLY with mixed polygon sizes, as read (trimesh returns them triangulated)."""
    raw = kwargs.get("metadata", {}).get("_ply_raw", {}).get("face", {}).get("data")  # type: ignore[attr-defined]
    if isinstance(raw, dict):
        for key in ("vertex_index", "vertex_indices"):
            if key in raw:
                return raw[key]
    return None


def _field(table: object, name: str) -> np.ndarray | None:
    """One property of a raw PLY element (trimesh: a dict of arrays, or a structured array)."""
    if isinstance(table, dict):
        return np.asarray(table[name]) if name in table else None
    if isinstance(table, np.ndarray) and table.dtype.names and name in table.dtype.names:
        return np.asarray(table[name])
    return None


def _ply_uvs(kwargs: dict[str, object], tri: np.ndarray, polygons: int) -> np.ndarray | None:
    """(F, 3, 2) texture coordinates per corner in the file's convention (origin bottom-left)."""
    raw = kwargs.get("metadata", {}).get("_ply_raw", {})  # type: ignore[attr-defined]
    texcoord = _field(raw.get("face", {}).get("data"), "texcoord")
    if texcoord is not None and texcoord.dtype.names:  # binary: (count, values)
        texcoord = np.asarray(texcoord["f1"])
    if texcoord is not None and texcoord.dtype != object and texcoord.shape == (polygons, 6) == (len(tri), 6):
        return texcoord.astype(np.float64).reshape(-1, 3, 2)
    vertex = raw.get("vertex", {}).get("data")
    for u_name, v_name in _VERTEX_UV:
        u, v = _field(vertex, u_name), _field(vertex, v_name)
        if u is not None and v is not None:
            uv = np.stack([u.reshape(-1), v.reshape(-1)], axis=1).astype(np.float64)
            return uv[tri] if len(tri) == 0 or tri.max() < len(uv) else None
    return None


def _ply_texture(mesh: ParsedMesh, payload: bytes, kwargs: dict[str, object], polygons: int,
                 siblings: Mapping[str, bytes] | None, explained: Mapping[str, str]) -> None:
    """The header's TextureFile as every part's texture, with its coordinates (or a note)."""
    names = references.ply_texture_names(payload)
    if not names:
        return
    uvs = _ply_uvs(kwargs, mesh.faces, polygons)
    if uvs is None or not np.isfinite(uvs).all():
        mesh.notes.append(f"the PLY texture {names[0][:80]!r} is not used: the faces have no texture "
                          "coordinates read here (a texcoord list per triangle, or s t / u v per vertex)")
        return
    texture: Texture | None = map_texture(TextureMap(names[0]), siblings, explained, mesh.notes)
    if texture is None:
        return
    if not mesh.parts:
        mesh.parts, mesh.face_parts = (FileMaterial("texture"),), np.zeros(len(mesh.faces), np.int32)
    mesh.parts = tuple(replace(part, texture=texture.name) for part in mesh.parts)
    mesh.textures = tuple(texture for _ in mesh.parts)
    uvs[..., 1] = 1.0 - uvs[..., 1]  # bottom-left origin -> glTF's top-left
    mesh.corner_uvs = uvs.astype(np.float32)


def read_ply(payload: bytes, siblings: Mapping[str, bytes] | None = None,
             explained: Mapping[str, str] | None = None) -> ParsedMesh:
    """A PLY's triangles, stored normals, colours and its TextureFile (from ``siblings``)."""
    from trimesh.exchange.ply import load_ply

    with parser_errors("ply"):
        kwargs = load_ply(io.BytesIO(payload), fix_texture=False, skip_materials=True)
        vertices, faces = kwargs.get("vertices"), kwargs.get("faces")
        if vertices is None or faces is None or len(faces) == 0:
            raise MeshError("the file contains no triangles")
        tri, polygon = triangulated(faces)
        source: np.ndarray | None = polygon
        mesh = ParsedMesh(np.asarray(vertices, dtype=np.float64), tri, kwargs.get("vertex_normals"))
        vertex, face = kwargs.get("vertex_colors"), kwargs.get("face_colors")
        if face is not None and vertex is None and len(face) != len(tri):
            lists = _ply_lists(kwargs)
            source = triangulated(lists)[1] if lists is not None else None
        as_linear = (lambda c: None if c is None or np.ndim(c) != 2 or np.shape(c)[1] < 3  # noqa: E731
                     else srgb_to_linear(unit_colors(np.asarray(c)[:, :3])))
        _apply_colors(mesh, as_linear(vertex), as_linear(face), source)
        _ply_texture(mesh, payload, kwargs, len(faces), siblings, explained or {})
    return mesh


# ------------------------------------------------------------------------------------------ OFF


def _off_colors(tokens: list[list[str]]) -> np.ndarray:
    values = np.array(tokens, dtype=np.float64).reshape(-1, 3)
    integers = not any(_NOT_INTEGER.search(t) for row in tokens for t in row)
    if integers and values.size and values.max() > 1.0:
        values /= 255.0
    values[~np.isfinite(values)] = 0.0
    return srgb_to_linear(values)


def _off_rows(payload: bytes) -> tuple[str, list[list[str]], list[list[str]]]:
    """(keyword prefix, vertex rows, face rows) as trimesh's OFF reader splits the text."""
    from trimesh.util import comment_strip, decode_text

    text = comment_strip(decode_text(payload)).strip()
    before, keyword, raw = re.split("(COFF|OFF)", text, maxsplit=1)
    lines = [line for line in (i.strip() for i in str.splitlines(str(raw))) if line]
    if not lines:
        raise ValueError("OFF file is missing the vertex/face count line")
    header = np.array(lines[0].split(), dtype=np.int64)
    if header.size < 2:
        raise ValueError("OFF file has a malformed vertex/face count line")
    nv, nf = int(header[0]), int(header[1])
    prefix = (before.split()[-1] if before.split() else "") + keyword[:-3]
    return prefix, [i.split() for i in lines[1 : nv + 1]], [i.split() for i in lines[nv + 1 : nv + nf + 1]]


def read_off(payload: bytes) -> ParsedMesh:
    """An OFF's triangles and colours (vertices and faces as trimesh reads them)."""
    notes: list[str] = []
    with parser_errors("off"):
        prefix, vrows, frows = _off_rows(payload)
        vertices = np.array([r[:3] for r in vrows], dtype=np.float64).reshape((len(vrows), 3))
        counts = [int(r[0]) for r in frows]
        polygons = [r[1 : n + 1] for r, n in zip(frows, counts, strict=True)]
        tri, source = triangulated([np.array(p, dtype=np.int64) for p in polygons])
        if len(tri) and (tri.min() < 0 or tri.max() >= len(vertices)):
            raise ValueError("OFF file has a face index outside the range of its vertices")
        mesh = ParsedMesh(vertices, tri)
        vertex = face = None
        start = 3 + (3 if "N" in prefix else 0)
        if "C" in prefix and "4" not in prefix and all(len(r) >= start + 3 for r in vrows):
            vertex = _off_colors([r[start : start + 3] for r in vrows])
        tails = [r[n + 1 :] for r, n in zip(frows, counts, strict=True)]
        if any(len(t) == 1 for t in tails):
            notes.append("OFF colour-map indices are not read")
        if vertex is None and tails and all(len(t) >= 3 for t in tails):
            face = _off_colors([t[:3] for t in tails])
        _apply_colors(mesh, vertex, face, source)
    mesh.notes = notes
    return mesh
