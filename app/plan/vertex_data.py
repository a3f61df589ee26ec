"""Vertex arrays ready for upload (float64 here; the renderer casts to float32).

Flat shading draws every triangle with its own three vertices carrying the face normal and the
centroid, so the vertex stage evaluates one intensity per face at its centroid. Gouraud and Phong
shading share indexed vertices with vertex normals (meshes.vertex_normals).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.mesh.load import Mesh, face_normals, vertex_normals
from app.scene.contract import Normals


@dataclass(frozen=True)
class Geometry:
    attributes: np.ndarray  # (n, k) float64 rows: position, normal[, centroid]
    indices: np.ndarray | None  # (F, 3) int64, None for a non-indexed (flat) draw
    layout: tuple[str, ...]  # attribute names in row order, 3 floats each

    @property
    def nbytes(self) -> int:
        size = self.attributes.shape[0] * self.attributes.shape[1] * 4
        return size + (self.indices.size * 4 if self.indices is not None else 0)


def flat_geometry(mesh: Mesh) -> Geometry:
    normals, _ = face_normals(mesh.vertices, mesh.faces)
    corners = mesh.vertices[mesh.faces]  # (F, 3, 3)
    centroids = corners.mean(axis=1)
    rows = np.concatenate(
        [corners, np.repeat(normals[:, None, :], 3, axis=1), np.repeat(centroids[:, None, :], 3, axis=1)],
        axis=2,
    ).reshape(-1, 9)
    return Geometry(rows, None, ("in_position", "in_normal", "in_centroid"))


def smooth_geometry(mesh: Mesh, options: Normals) -> Geometry:
    positions, normals, faces = vertex_normals(
        mesh, weighting=options.weighting, crease_angle=options.crease_angle, recompute=options.recompute
    )
    return Geometry(np.concatenate([positions, normals], axis=1), faces, ("in_position", "in_normal"))


def geometry_for(mesh: Mesh, shading: str, options: Normals) -> Geometry:
    return flat_geometry(mesh) if shading == "flat" else smooth_geometry(mesh, options)
