"""glTF 2.0 (.gltf and GLB) with its materials: geometry by trimesh, from bytes only.

The document and its buffers are read here (checked by app/mesh/gltf_check.py): the GLB's BIN chunk
as trimesh reads it, base64 data URIs, files beside the mesh from ``siblings``. trimesh gets the
document with every buffer renamed to a key of a resolver over those bytes (so it reads nothing by
name) and every mesh renamed ``facet-mesh-<index>``, so that each geometry it returns names the
primitive it came from (``primitive_names`` repeats trimesh's naming); it never reads materials or
textures. Materials and COLOR_0 are read from the document (app/mesh/gltf_materials.py), the
base-colour textures and their coordinates too (app/mesh/gltf_textures.py).
"""

from __future__ import annotations

import base64
import json
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np

from app.common.errors import MeshError
from app.mesh import references
from app.mesh.gltf_check import GltfParts
from app.mesh.gltf_materials import mixed_sides_note, primitive_part, read_colors, texture_notes
from app.mesh.gltf_textures import TextureReader
from app.mesh.parsed import FileMaterial, ParsedMesh
from app.mesh.scenes import GivenFiles, Placed, join, load_scene, placed_geometry
from app.mesh.texture import Texture

_KEPT_MODES = (0, 1, 4, 5)  # points, lines, triangles, strips: the modes trimesh makes a geometry of
MISMATCH_NOTE = "the glTF materials could not be matched to the primitives read; they are not used"


def buffer_bytes(
    document: dict[str, Any], binary: bytes | None, siblings: Mapping[str, bytes] | None
) -> list[bytes]:
    """Every buffer's bytes (the checks made sure each one is there)."""
    out = []
    for i, buffer in enumerate(document.get("buffers", [])):
        uri = buffer.get("uri")
        if uri is None:
            out.append(binary if (i == 0 and binary is not None) else b"")
        elif references.is_data_uri(uri):
            try:
                out.append(base64.b64decode(uri[uri.index("base64,") + 7 :]))  # as trimesh decodes it
            except ValueError as exc:  # binascii.Error, or a character outside ASCII
                raise MeshError(f"glTF buffer {i} has a data URI that is not valid base64 ({exc})") from exc
        else:
            blob = references.lookup(siblings or {}, uri, uri=True)
            out.append(b"" if blob is None else blob)
    return out


def primitive_names(document: dict[str, Any]) -> dict[str, tuple[int, int]]:
    """The name trimesh gives each primitive's geometry -> (mesh index, primitive index), with the
    meshes named ``facet-mesh-<index>`` (trimesh's loop: a unique name per primitive, kept for the
    modes it makes geometry of)."""
    from trimesh.util import unique_name

    taken: dict[str, None] = {}
    counts: dict[str | None, int] = {}
    out = {}
    for i, mesh in enumerate(document.get("meshes", [])):
        for p, primitive in enumerate(mesh.get("primitives", [])):
            name = unique_name(f"facet-mesh-{i}", taken, counts=counts)
            if primitive.get("mode", 4) in _KEPT_MODES:
                taken[name] = None
                out[name] = (i, p)
    return out


def _renamed(document: dict[str, Any]) -> bytes:
    header = dict(document)
    header["buffers"] = [dict(b, uri=f"facet-buffer-{i}") for i, b in enumerate(document.get("buffers", []))]
    header["meshes"] = [dict(m, name=f"facet-mesh-{i}") for i, m in enumerate(document.get("meshes", []))]
    return json.dumps(header).encode()


def read_gltf(checked: GltfParts, binary: bool, siblings: Mapping[str, bytes] | None,
              max_triangles: int) -> ParsedMesh:
    """The triangles the glTF scene places, with the materials of their primitives."""
    document = checked.document
    buffers = buffer_bytes(document, checked.binary, siblings)
    resolver = GivenFiles({f"facet-buffer-{i}": blob for i, blob in enumerate(buffers)})
    scene = load_scene(_renamed(document), "gltf", resolver, label="glb" if binary else "gltf")
    placed = placed_geometry(scene, max_triangles)
    mesh = join(placed)
    mesh.notes = texture_notes(document)
    _attach(mesh, placed, document, buffers, TextureReader(document, buffers, siblings, mesh.notes))
    mesh.notes.extend(mixed_sides_note(mesh.parts))
    return mesh


def _primitive(
    document: dict[str, Any], names: dict[str, tuple[int, int]], piece: Placed
) -> dict[str, Any] | None:
    """The primitive a placed geometry came from, checked by its vertex count; None if unknown."""
    where = names.get(piece.name)
    if where is None:
        return None
    primitive = document["meshes"][where[0]]["primitives"][where[1]]
    count = document["accessors"][primitive["attributes"]["POSITION"]]["count"]
    return primitive if len(piece.geometry.vertices) == count else None


def _colors(document: dict[str, Any], buffers: list[bytes], primitive: dict[str, Any], piece: Placed,
            cache: dict[int, np.ndarray | None], notes: list[str]) -> np.ndarray | None:
    """The primitive's COLOR_0 per vertex of ``piece``, or None."""
    source = primitive["attributes"].get("COLOR_0")
    colors = None
    known = isinstance(source, int) and not isinstance(source, bool)
    if known and 0 <= source < len(document["accessors"]):
        if source not in cache:
            cache[source] = read_colors(document, buffers, source)
        colors = cache[source]
        if colors is None or len(colors) != len(piece.geometry.vertices):
            colors = None
    if colors is None and source is not None:
        notes.append("a glTF COLOR_0 that is not a readable colour per vertex is not used")
    return colors


def _textured(reader: TextureReader, primitive: dict[str, Any], key: object, count: int
              ) -> tuple[Texture | None, np.ndarray | None]:
    """The part's texture and the primitive's (V, 2) coordinates for it, or (None, None)."""
    if not isinstance(key, int):
        return None, None
    material = reader.document["materials"][key]
    texture, texcoord, matrix = reader.base_color(material)
    if texture is None:
        if isinstance(material, dict) and material.get("alphaMode") == "MASK":
            reader.notes.append(f"glTF material {key} has alphaMode MASK without a texture: drawn opaque")
        return None, None
    uvs = reader.uvs(primitive, texcoord, matrix)
    if uvs is None or len(uvs) != count:
        reader.notes.append(f"a glTF primitive has no readable TEXCOORD_{str(texcoord)[:10]} for its "
                            "texture; it takes the factor colour")
        return None, None
    return texture, uvs


def _attach(mesh: ParsedMesh, placed: list[Placed], document: dict[str, Any], buffers: list[bytes],
            reader: TextureReader) -> None:
    names = primitive_names(document)
    keys: dict[object, int] = {}
    table: list[FileMaterial] = []
    textures: list[Texture | None] = []
    face_parts: list[np.ndarray] = []
    corners: list[np.ndarray | None] = []
    uvs: list[np.ndarray | None] = []
    colors_cache: dict[int, np.ndarray | None] = {}
    for piece in placed:
        primitive = _primitive(document, names, piece)
        if primitive is None:
            mesh.notes.append(MISMATCH_NOTE)
            return
        colors = _colors(document, buffers, primitive, piece, colors_cache, mesh.notes)
        key, material = primitive_part(document, primitive, colors is not None, mesh.notes)
        texture, piece_uvs = _textured(reader, primitive, key, len(piece.geometry.vertices))
        if (key, texture is not None) not in keys:
            keys[(key, texture is not None)] = len(table)
            table.append(material if texture is None else replace(material, texture=texture.name))
            textures.append(texture)
        face_parts.append(np.full(len(piece.faces), keys[(key, texture is not None)], np.int32))
        corners.append(None if colors is None else colors[piece.faces])
        uvs.append(None if piece_uvs is None else piece_uvs[piece.faces])
    if table == [FileMaterial("scene")]:
        return  # no primitive has a material or colours: the file has none
    mesh.parts, mesh.face_parts = tuple(table), np.concatenate(face_parts)
    mesh.corner_colors = _filled(face_parts, corners, 3, 1.0)
    if any(t is not None for t in textures):
        mesh.textures, mesh.corner_uvs = tuple(textures), _filled(face_parts, uvs, 2, 0.0)


def _filled(face_parts: list[np.ndarray], corners: list[np.ndarray | None], width: int,
            fill: float) -> np.ndarray | None:
    """Per-corner arrays of the pieces joined (F, 3, width) float32, ``fill`` for pieces without;
    None where no piece has any."""
    if all(c is None for c in corners):
        return None
    pairs = zip(face_parts, corners, strict=True)
    return np.concatenate([np.full((len(f), 3, width), fill) if c is None else c for f, c in pairs]
                          ).astype(np.float32)
