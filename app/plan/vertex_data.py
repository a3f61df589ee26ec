"""Vertex arrays ready for upload (float64 here; the GPU casts to float32), and the key that says
which arrays a plan needs (the GPU caches uploaded buffers by mesh content and that key).

Flat shading draws every triangle with its own three vertices carrying the face normal and the
centroid, so the vertex stage evaluates one intensity per face at its centroid. Gouraud and Phong
shading share indexed vertices with vertex normals (``Mesh.vertex_normals``, cached).

With per-part materials every vertex also carries its part's row of the material table
(``in_material``) and its colour multiplier of Od (``in_tint``): vertices are split where parts or
corner colours meet, so that flat uses the face's part, Gouraud and Phong interpolate within one.
With textures, every vertex carries its texture coordinates too (``in_uv``, split where corners
differ: a UV seam), and the triangles are sorted by part (stable), so that each part is one range
of the draw (``Geometry.part_ranges``): one draw per part, each with its own texture and sampler.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from app.mesh import Mesh
from app.mesh.normals import group_rows
from app.plan.surfaces import SurfaceTable
from app.scene import Normals


@dataclass(frozen=True)
class Geometry:
    attributes: np.ndarray  # (n, k) float64 rows: position, normal[, centroid][, material, tint]
    indices: np.ndarray | None  # (F, 3) int64, None for a non-indexed (flat) draw
    layout: tuple[tuple[str, int], ...]  # (attribute name, floats) in row order
    part_ranges: tuple[tuple[int, int], ...] = ()  # textured: per part (first vertex, count) drawn

    @property
    def nbytes(self) -> int:
        size = self.attributes.shape[0] * self.attributes.shape[1] * 4
        return size + (self.indices.size * 4 if self.indices is not None else 0)


@dataclass(frozen=True)
class VertexData:
    """Which vertex arrays a render needs: per-face (flat) or smooth with these normal options,
    and whether they carry the material table's row and the corner colours."""

    kind: Literal["flat", "smooth"]
    normals: Normals | None = None  # the options of smooth vertex normals
    parts: bool = False  # in_material and in_tint
    tinted: bool = False  # in_tint from the file's corner colours (else 1)
    textured: bool = False  # in_uv, and the triangles in ranges by part

    @classmethod
    def for_shading(cls, shading: str, normals: Normals, surfaces: SurfaceTable | None = None) -> VertexData:
        parts, tinted = surfaces is not None, surfaces is not None and surfaces.corner_colors is not None
        textured = surfaces is not None and surfaces.textured
        if shading == "flat":
            return cls("flat", None, parts, tinted, textured)
        return cls("smooth", normals, parts, tinted, textured)

    def build(self, mesh: Mesh) -> Geometry:
        geometry = flat_geometry(mesh) if self.kind == "flat" else smooth_geometry(mesh, self._normals())
        return with_materials(geometry, mesh, self) if self.parts else geometry

    def _normals(self) -> Normals:
        assert self.normals is not None
        return self.normals


def flat_geometry(mesh: Mesh) -> Geometry:
    normals, _ = mesh.face_normals
    corners = mesh.vertices[mesh.faces]  # (F, 3, 3)
    centroids = corners.mean(axis=1)
    rows = np.concatenate(
        [corners, np.repeat(normals[:, None, :], 3, axis=1), np.repeat(centroids[:, None, :], 3, axis=1)],
        axis=2,
    ).reshape(-1, 9)
    return Geometry(rows, None, (("in_position", 3), ("in_normal", 3), ("in_centroid", 3)))


def smooth_geometry(mesh: Mesh, options: Normals) -> Geometry:
    smooth = mesh.vertex_normals(options)
    rows = np.concatenate([smooth.positions, smooth.normals], axis=1)
    return Geometry(rows, smooth.faces, (("in_position", 3), ("in_normal", 3)))


def corner_tints(mesh: Mesh, tinted: bool) -> np.ndarray:
    """(F, 3, 3) colour multipliers of Od per triangle corner (1 where the file gives none)."""
    colors = mesh.materials.corner_colors if mesh.materials is not None and tinted else None
    return np.ones((mesh.triangle_count, 3, 3)) if colors is None else colors.astype(np.float64)


def with_materials(geometry: Geometry, mesh: Mesh, data: VertexData) -> Geometry:
    """``geometry`` with each vertex's material row and tint (and texture coordinates); indexed
    vertices are split where the corners that share one differ in any of them."""
    materials = mesh.materials
    assert materials is not None
    parts = materials.face_parts.astype(np.float64)
    tints = corner_tints(mesh, data.tinted)
    layout = (*geometry.layout, ("in_material", 1), ("in_tint", 3))
    uvs = np.zeros((len(parts) * 3, 0))
    if data.textured:
        assert materials.corner_uvs is not None
        layout, uvs = (*layout, ("in_uv", 2)), materials.corner_uvs.reshape(-1, 2).astype(np.float64)
    if geometry.indices is None:  # flat: one vertex per corner; the face's tint at its centroid
        extra = np.repeat(np.c_[parts, tints.mean(axis=1)], 3, axis=0)
        rows = np.c_[geometry.attributes, extra, uvs]
        return _by_part(Geometry(rows, None, layout), materials.face_parts, data.textured)
    corner_vertex = geometry.indices.reshape(-1)
    keys = np.c_[corner_vertex, np.repeat(parts, 3), tints.reshape(-1, 3), uvs]
    first, inverse = group_rows(keys)
    rows = np.c_[geometry.attributes[corner_vertex[first]], keys[first, 1:]]
    return _by_part(Geometry(rows, inverse.reshape(-1, 3), layout), materials.face_parts, data.textured)


def _by_part(geometry: Geometry, face_parts: np.ndarray, textured: bool) -> Geometry:
    """Textured: the triangles sorted by part (stable) with each part's range of corners."""
    if not textured:
        return geometry
    order = np.argsort(face_parts, kind="stable")
    counts = 3 * np.bincount(face_parts, minlength=int(face_parts.max()) + 1)
    ranges = tuple((int(start), int(count)) for start, count in zip(np.cumsum(counts) - counts, counts,
                                                                      strict=True))
    if geometry.indices is None:
        width = geometry.attributes.shape[1]
        rows = geometry.attributes.reshape(-1, 3, width)[order].reshape(-1, width)
        return Geometry(rows, None, geometry.layout, ranges)
    return Geometry(geometry.attributes, geometry.indices[order], geometry.layout, ranges)
