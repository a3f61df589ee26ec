"""The materials of a ``Mesh`` as validated arrays: parts, the part of each triangle, and what each
triangle corner carries beside its position (a colour multiplier of Od, texture coordinates), with
a base-colour texture per part (../shared/DESIGN.md §3, "Materials from the file")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.common.errors import MeshError
from app.mesh.parsed import FileMaterial
from app.mesh.texture import Texture


@dataclass(frozen=True, eq=False)
class MeshMaterials:
    """The materials a file gives its triangles (DESIGN.md §3, "Materials from the file"), with
    what each triangle corner carries beside its position: a colour multiplier of Od and texture
    coordinates. Corners stay aligned with the faces through the vertex merge (faces keep order)."""

    parts: tuple[FileMaterial, ...]  # one per part, at least one
    face_parts: np.ndarray  # (F,) int32: the part of each triangle
    corner_colors: np.ndarray | None = None  # (F, 3, 3) float32 in [0, 1]: linear multipliers of Od
    corner_uvs: np.ndarray | None = None  # (F, 3, 2) float32 texture coordinates, (0, 0) top-left
    textures: tuple[Texture | None, ...] = ()  # per part: its base-colour texture (empty: none)

    @property
    def names(self) -> list[str]:
        return [part.name for part in self.parts]

    @property
    def textured(self) -> bool:
        return self.corner_uvs is not None and any(t is not None for t in self.textures)

    def texture_of(self, part: int) -> Texture | None:
        return self.textures[part] if self.textured and part < len(self.textures) else None

    def arrays(self) -> list[np.ndarray]:
        """The per-triangle arrays held (for freezing, sizing and hashing)."""
        return [a for a in (self.face_parts, self.corner_colors, self.corner_uvs) if a is not None]

    def nbytes(self) -> int:
        held = sum(a.nbytes for a in self.arrays())
        return held + sum(len(t.data) for t in self.textures if t is not None)


def _corner_array(values: np.ndarray | None, faces: int, width: int, what: str) -> np.ndarray | None:
    if values is None:
        return None
    array = np.asarray(values, dtype=np.float32)
    if array.shape != (faces, 3, width) or not np.isfinite(array).all():
        raise MeshError(f"the mesh's {what} do not match its triangles")
    return array


def validate_materials(
    parts: tuple[FileMaterial, ...],
    face_parts: np.ndarray | None,
    corner_colors: np.ndarray | None,
    faces: int,
    corner_uvs: np.ndarray | None = None,
    textures: tuple[Texture | None, ...] = (),
) -> MeshMaterials | None:
    """The file's materials checked against the triangle count; None where the file has none."""
    if not parts:
        return None
    index = np.zeros(faces, np.int32) if face_parts is None else np.asarray(face_parts, dtype=np.int32)
    if index.shape != (faces,) or (faces and (index.min() < 0 or index.max() >= len(parts))):
        raise MeshError("the mesh's materials do not match its triangles")
    colors = _corner_array(corner_colors, faces, 3, "colours")
    colors = None if colors is None else np.clip(colors, 0.0, 1.0)
    uvs = _corner_array(corner_uvs, faces, 2, "texture coordinates")
    if textures and len(textures) != len(parts):
        raise MeshError("the mesh's textures do not match its parts")
    if uvs is None or not any(t is not None for t in textures):
        uvs, textures = None, ()
    return MeshMaterials(tuple(parts), index, colors, uvs, tuple(textures))
