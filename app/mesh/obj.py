"""Wavefront OBJ with its MTL materials: geometry by trimesh from bytes, materials by app/mesh/mtl.py.

Each ``usemtl`` group is one part named by its material; faces before any ``usemtl`` form a part
"scene" (the scene's material), and a ``usemtl`` name the MTL does not define is a part whose fields
are all the scene's (with a note). An OBJ without a readable MTL has no materials (None).

The MTL files (all ``mtllib`` names, in order; the first definition of a name wins) come from
``siblings`` (app/mesh/siblings.py), read before parsing. trimesh never sees them: it gets a
stand-in MTL that defines only the ``usemtl`` names (no texture maps, so it asks for nothing else),
so that each geometry it returns carries its group's material name.
"""

from __future__ import annotations

import re
from collections.abc import Mapping

import numpy as np

from app.mesh import references
from app.mesh.colors import SCENE_PART
from app.mesh.mtl import TEXTURE_NOTE, file_material, parse_mtl
from app.mesh.parsed import FileMaterial, ParsedMesh
from app.mesh.scenes import NoExternalFiles, join, load_scene, placed_geometry
from app.mesh.siblings import MAX_MTL_BYTES, mtl_note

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
               notes: list[str]) -> dict[str, FileMaterial]:
    """The materials of every MTL file the OBJ names that ``siblings`` holds, by name."""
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
                    if entry.maps:
                        notes.append(TEXTURE_NOTE)
    return found


def read_obj(payload: bytes, max_triangles: int, siblings: Mapping[str, bytes] | None = None,
             explained: Mapping[str, str] | None = None) -> ParsedMesh:
    """The OBJ's triangles with its materials (from the MTL files among ``siblings``)."""
    notes: list[str] = []
    materials = _materials(payload, siblings, explained or {}, notes)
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
    parts: dict[str, int] = {}
    table: list[FileMaterial] = []
    keys = []
    for piece in placed:
        name = getattr(getattr(piece.geometry.visual, "material", None), "name", None)
        if name is not None and name not in used:
            name = None  # trimesh's own default material name: no usemtl
        key = "\0scene" if name is None else str(name)
        if key not in parts:
            parts[key] = len(table)
            if name is None:
                table.append(SCENE_PART)
            else:
                if name not in materials:
                    notes.append(f"the OBJ uses material {name[:60]!r}, which no material file defines")
                table.append(materials.get(name, FileMaterial(name)))
        keys.append(np.full(len(piece.faces), parts[key], np.int32))
    mesh.parts, mesh.face_parts, mesh.notes = tuple(table), np.concatenate(keys), notes
    return mesh
