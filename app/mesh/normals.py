"""Face and vertex normals in vectorised numpy (never trimesh's per-vertex Python fallback).

Vertex normals follow the lecture: the average of the normals of the faces around a vertex
("mean"), plus area- and angle-weighted variants, and a crease angle that keeps hard edges hard by
splitting vertices (app/mesh/crease.py, linear in the corners). Degenerate faces contribute
nothing and no result is ever NaN/Inf or non-unit.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from app.mesh.crease import Corners, split_creases
from app.mesh.vector_rows import dot_rows, sum_rows_by, unitize_rows
from app.mesh.vector_rows import group_rows as group_rows


class MeshArrays(Protocol):
    """What the normals need of a mesh (app.mesh.model.Mesh has it)."""

    @property
    def vertices(self) -> np.ndarray: ...
    @property
    def faces(self) -> np.ndarray: ...
    @property
    def normals(self) -> np.ndarray | None: ...

WEIGHTINGS = ("mean", "area", "angle")

_DEGENERATE_SIN = 1e-10  # |e1 x e2| <= this * |e1| |e2|: the face has no usable normal


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (F, 3) and areas (F,). A degenerate face gets normal (0,0,0), area 0."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    p0 = v[f[:, 0]]
    e1 = v[f[:, 1]] - p0
    e2 = v[f[:, 2]] - p0
    c = np.cross(e1, e2)
    length = np.sqrt(dot_rows(c, c))
    scale = np.sqrt(dot_rows(e1, e1) * dot_rows(e2, e2))
    ok = np.isfinite(length) & (length > 0) & (length > _DEGENERATE_SIN * scale)
    normals = np.zeros_like(c)
    normals[ok] = c[ok] / length[ok, None]
    return normals, np.where(ok, 0.5 * length, 0.0)


def _corner_weights(v: np.ndarray, f: np.ndarray, areas: np.ndarray, weighting: str) -> np.ndarray:
    """(F, 3) weight of each face at each of its corners; 0 for degenerate faces."""
    ok = areas > 0
    if weighting == "mean":
        return np.repeat(ok.astype(np.float64)[:, None], 3, axis=1)
    if weighting == "area":
        return np.repeat(areas[:, None], 3, axis=1)
    p0, p1, p2 = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e0, e1, e2 = p1 - p0, p2 - p1, p0 - p2  # corner k lies between e_k and -e_(k-1)
    dots = -np.column_stack([dot_rows(e0, e2), dot_rows(e1, e0), dot_rows(e2, e1)])
    angles = np.arctan2(np.repeat(2.0 * areas[:, None], 3, axis=1), dots)
    return np.where(ok[:, None], angles, 0.0)


def corner_data(mesh: MeshArrays, weighting: str) -> Corners:
    """Every corner's vertex, face normal and weight, and the smooth (uncreased) vertex normals."""
    v, f = mesh.vertices, mesh.faces
    nv = len(v)
    fn, areas = face_normals(v, f)
    w = _corner_weights(v, f, areas, weighting).ravel()
    cv = f.ravel()
    cfn = np.repeat(fn, 3, axis=0)  # (3F, 3) normal of each corner's face
    good = np.repeat(areas > 0, 3)
    # fallback: the normal of some adjacent non-degenerate face, else +z
    fallback = np.tile([0.0, 0.0, 1.0], (nv, 1))
    fallback[cv[good]] = cfn[good]
    smooth = unitize_rows(*sum_rows_by(cv, cfn, w, nv), fallback)
    return Corners(cv, cfn, w, good, smooth)


def vertex_normals(
    mesh: MeshArrays,
    weighting: str = "mean",
    crease_angle: float | None = None,
    recompute: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-vertex unit normals ready for upload: (positions (V',3), normals (V',3), faces (F,3)).

    weighting: "mean" (plain average of the unit normals of the faces around a vertex, the
    lecture's method), "area" or "angle" (corner angle). crease_angle (degrees): a face only
    averages with the faces around the vertex whose normals are within that angle of its own, so
    vertices are split along hard edges; a mesh where nearly every edge is a crease is returned as
    its faces (app/mesh/crease.py, ``drawn_as_faces``). Normals stored in the file are returned as
    they are unless recompute is true (a file's normals already say which edges are hard:
    DESIGN.md §3). Without a crease angle V' == V.
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {', '.join(WEIGHTINGS)}, not {weighting!r}")
    if crease_angle is not None and not (math.isfinite(crease_angle) and crease_angle >= 0):
        raise ValueError("crease_angle must be a finite number of degrees >= 0")
    v, f = mesh.vertices, mesh.faces
    if mesh.normals is not None and not recompute:  # the file's own normals, as they are
        return v, mesh.normals, f
    corners = corner_data(mesh, weighting)
    if crease_angle is None or crease_angle >= 180.0:
        return v, corners.smooth, f
    return split_creases(v, corners, crease_angle)
