"""Vertex arrays ready for upload (float64 here; the GPU casts to float32), and the key that says
which arrays a plan needs (the GPU caches uploaded buffers by mesh content and that key).

Flat shading draws every triangle with its own three vertices carrying the face normal and the
centroid, so the vertex stage evaluates one intensity per face at its centroid. Gouraud and Phong
shading share indexed vertices with vertex normals (``Mesh.vertex_normals``, cached).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from app.mesh import Mesh
from app.scene import Normals


@dataclass(frozen=True)
class Geometry:
    attributes: np.ndarray  # (n, k) float64 rows: position, normal[, centroid]
    indices: np.ndarray | None  # (F, 3) int64, None for a non-indexed (flat) draw
    layout: tuple[str, ...]  # attribute names in row order, 3 floats each

    @property
    def nbytes(self) -> int:
        size = self.attributes.shape[0] * self.attributes.shape[1] * 4
        return size + (self.indices.size * 4 if self.indices is not None else 0)


@dataclass(frozen=True)
class VertexData:
    """Which vertex arrays a render needs: per-face (flat) or smooth with these normal options."""

    kind: Literal["flat", "smooth"]
    normals: Normals | None = None  # the options of smooth vertex normals

    @classmethod
    def for_shading(cls, shading: str, normals: Normals) -> VertexData:
        return cls("flat") if shading == "flat" else cls("smooth", normals)

    def build(self, mesh: Mesh) -> Geometry:
        if self.kind == "flat":
            return flat_geometry(mesh)
        assert self.normals is not None
        return smooth_geometry(mesh, self.normals)


def flat_geometry(mesh: Mesh) -> Geometry:
    normals, _ = mesh.face_normals
    corners = mesh.vertices[mesh.faces]  # (F, 3, 3)
    centroids = corners.mean(axis=1)
    rows = np.concatenate(
        [corners, np.repeat(normals[:, None, :], 3, axis=1), np.repeat(centroids[:, None, :], 3, axis=1)],
        axis=2,
    ).reshape(-1, 9)
    return Geometry(rows, None, ("in_position", "in_normal", "in_centroid"))


def smooth_geometry(mesh: Mesh, options: Normals) -> Geometry:
    smooth = mesh.vertex_normals(options)
    rows = np.concatenate([smooth.positions, smooth.normals], axis=1)
    return Geometry(rows, smooth.faces, ("in_position", "in_normal"))
