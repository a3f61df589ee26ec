"""Wavefront OBJ with its MTL materials: geometry by trimesh from bytes, materials by app/mesh/mtl.py.

Each ``usemtl`` group is one part named by its material; faces before any ``usemtl`` form a part
"scene" (the scene's material), and a ``usemtl`` name the MTL does not define is a part whose fields
are all the scene's (with a note). An OBJ without a readable MTL has no materials (None).

The MTL files (all ``mtllib`` names, in order; the first definition of a name wins) come from
``siblings`` (app/mesh/siblings.py), read before parsing. trimesh never sees them: it gets a
stand-in MTL that defines only the ``usemtl`` names (no texture maps, so it asks for nothing else),
so that each geometry it returns carries its group's material name (and its ``vt`` coordinates,
per vertex). A material's ``map_Kd`` is its part's texture (app/mesh/texture.py), read from
``siblings`` like the MTL; ``vt`` has its origin at the image's bottom-left, so v is flipped into
glTF's convention (top-left) after the map's ``-s``/``-o``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from app.mesh import references
from app.mesh.colors import SCENE_PART
from app.mesh.mtl import TEXTURE_NOTE, TextureMap, file_material, parse_mtl
from app.mesh.parsed import FileMaterial, ParsedMesh
from app.mesh.scenes import NoExternalFiles, join, load_scene, placed_geometry
from app.mesh.siblings import MAX_MTL_BYTES, mtl_note
from app.mesh.texture import Sampler, Texture, Wrap, open_texture, texture_note

_USEMTL = re.compile(r"usemtl ([^\n]*)")  # where trimesh's OBJ reader finds them


class _StandIn(NoExternalFiles):
    """Answers trimesh's one request (its first ``mtllib`` line, whatever it says) with the stand-in;
    any later request (a texture: never asked for, the stand-in names none) is refused."""

    def __init__(self, mtl: bytes):
        self.mtl: bytes | None = mtl

    def get(self, key: str) -> bytes:
        mtl, self.mtl = self.mtl, None
        return mtl if mtl is not None else super().get(key)

    __getitem__ = get


def _usemtl_names(text: str, notes: list[str]) -> dict[str, None]:
    """The ``usemtl`` names as trimesh reads them, in order; a name with control characters in it
    (``usemtl red\\rmap_Kd tex.png``: trimesh's MTL reader would take the CR for a line end) is
    left out of the stand-in, with a note, so its faces take the scene's material."""
    used: dict[str, None] = {}
    for match in _USEMTL.finditer(text):
        name = match.group(1).strip()
        if references.CONTROL.search(name):
            notes.append(f"the OBJ's material name {name[:60]!r} contains control characters: not read")
        elif name:
            used[name] = None
    return used


def _materials(payload: bytes, siblings: Mapping[str, bytes] | None, explained: Mapping[str, str],
               notes: list[str], maps: dict[str, TextureMap]) -> dict[str, FileMaterial]:
    """The materials of every MTL file the OBJ names that ``siblings`` holds, by name (their
    ``map_Kd`` into ``maps``)."""
    found: dict[str, FileMaterial] = {}
    exists = (lambda name: name in siblings) if siblings is not None else None
    for name in references.mtllib_names(payload, exists):
        blob = None if siblings is None else references.lookup(siblings, name)
        reason = references.problem(name)
        if name in explained:
            notes.append(explained[name])
        elif siblings is None:
            notes.append(mtl_note(name, "the mesh was given alone (self-contained)"))
        elif reason is not None:
            notes.append(mtl_note(name, reason))
        elif blob is None:
            notes.append(mtl_note(name, "it was not given beside the mesh"))
        elif len(blob) > MAX_MTL_BYTES:
            notes.append(mtl_note(name, f"it has {len(blob)} bytes, more than the limit of {MAX_MTL_BYTES}"))
        else:
            entries, parse_notes = parse_mtl(references.decode_text(blob))
            notes.extend(parse_notes)
            for key, entry in entries.items():
                if key not in found:
                    found[key] = file_material(entry, notes)
                    if entry.unsampled_maps:
                        notes.append(TEXTURE_NOTE)
                    if entry.diffuse_map is not None:
                        maps[key] = entry.diffuse_map
    return found


def map_texture(entry: TextureMap, siblings: Mapping[str, bytes] | None, explained: Mapping[str, str],
             notes: list[str]) -> Texture | None:
    """The image a ``map_Kd`` (or a PLY ``comment TextureFile``) names, opened, or None with a note
    saying why not."""
    if entry.name in explained:  # the gatherer said why it did not read it
        notes.append(explained[entry.name])
        return None
    reason = references.problem(entry.name)
    blob = None if siblings is None or reason else references.lookup(siblings, entry.name)
    if blob is None:
        reason = reason or ("the mesh was given alone (self-contained)" if siblings is None
                            else "it was not given beside the mesh")
        notes.append(texture_note(entry.name, reason))
        return None
    wrap: Wrap = "clamp" if entry.clamp else "repeat"
    opened = open_texture(blob, entry.name, Sampler(wrap, wrap))
    if isinstance(opened, str):
        notes.append(opened)
        return None
    return opened


def _piece_uvs(geometry: object, entry: TextureMap) -> np.ndarray | None:
    """A piece's ``vt`` per vertex in glTF's convention (after -s and -o), or None without."""
    uv = getattr(getattr(geometry, "visual", None), "uv", None)
    vertices = getattr(geometry, "vertices", None)
    if uv is None or vertices is None or np.shape(uv) != (len(vertices), 2):
        return None
    moved = np.asarray(uv, dtype=np.float64)[:, :2] * entry.scale + entry.offset
    return np.c_[moved[:, 0], 1.0 - moved[:, 1]]


def read_obj(payload: bytes, max_triangles: int, siblings: Mapping[str, bytes] | None = None,
             explained: Mapping[str, str] | None = None) -> ParsedMesh:
    """The OBJ's triangles with its materials (from the MTL files among ``siblings``)."""
    notes: list[str] = []
    maps: dict[str, TextureMap] = {}
    materials = _materials(payload, siblings, explained or {}, notes, maps)
    if not materials:
        mesh = join(placed_geometry(load_scene(payload, "obj", NoExternalFiles()), max_triangles))
        mesh.notes = notes
        return mesh
    text = references.decode_text(payload).replace("\r\n", "\n").replace("\\\n", "")
    used = _usemtl_names(text, notes)
    stand_in = "".join(f"newmtl {name}\n" for name in used).encode()
    scene = load_scene(payload, "obj", _StandIn(stand_in), skip_materials=False)
    placed = placed_geometry(scene, max_triangles)
    mesh = join(placed)
    parts: dict[tuple[str, bool], int] = {}
    table: list[FileMaterial] = []
    textures: dict[str, Texture | None] = {}
    part_textures: list[Texture | None] = []
    keys, uvs = [], []
    for piece in placed:
        name = getattr(getattr(piece.geometry.visual, "material", None), "name", None)
        if name is not None and name not in used:
            name = None  # trimesh's own default material name: no usemtl
        texture, piece_uvs = None, None
        if name is not None and name in maps:
            if name not in textures:
                textures[name] = map_texture(maps[name], siblings, explained or {}, notes)
            piece_uvs = _piece_uvs(piece.geometry, maps[name]) if textures[name] is not None else None
            texture = textures[name] if piece_uvs is not None else None
            if textures[name] is not None and piece_uvs is None:
                notes.append(f"faces of material {name[:60]!r} have no texture coordinates (vt); they take "
                             "its colour")
        key = ("\0scene" if name is None else str(name), texture is not None)
        if key not in parts:
            parts[key] = len(table)
            part_textures.append(texture)
            if name is None:
                table.append(SCENE_PART)
            else:
                if name not in materials:
                    notes.append(f"the OBJ uses material {name[:60]!r}, which no material file defines")
                material = materials.get(name, FileMaterial(name))
                table.append(material if texture is None else replace(material, texture=texture.name))
        keys.append(np.full(len(piece.faces), parts[key], np.int32))
        uvs.append(np.zeros((len(piece.faces), 3, 2)) if piece_uvs is None else piece_uvs[piece.faces])
    mesh.parts, mesh.face_parts, mesh.notes = tuple(table), np.concatenate(keys), notes
    if any(t is not None for t in part_textures):
        mesh.textures, mesh.corner_uvs = tuple(part_textures), np.concatenate(uvs).astype(np.float32)
    return mesh
