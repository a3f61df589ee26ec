"""Test-only reference: the pairwise crease computation as it was before issue 21 (every pair of
distinct face normals around each vertex that is not smooth), kept verbatim so that the linear
method of app/mesh/crease.py can be compared with it (tests/mesh/test_normals_crease.py).

Quadratic in the faces of a vertex; vertices with more than 1,024 distinct normals had them
bucketed coarser. Not for production use.
"""

from __future__ import annotations

import math

import numpy as np

from app.mesh.normals import MeshArrays, corner_data, group_rows
from app.mesh.vector_rows import dot_rows, sum_rows_by, unitize_rows

_PAIR_CHUNK = 1 << 20  # unit pairs evaluated per step of the crease computation
_MAX_UNITS_PER_VERTEX = 1024  # distinct normals at one vertex before they are bucketed coarser
_KEY_QUANTUM = 1e-9  # normals closer than this (per component) count as equal


def reference_vertex_normals(
    mesh: MeshArrays, weighting: str, crease_angle: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions, normals, faces) of the pre-issue-21 vertex_normals with recomputed normals."""
    corners = corner_data(mesh, weighting)
    if crease_angle >= 180.0:
        return mesh.vertices, corners.smooth, mesh.faces
    return _split_creases(mesh.vertices, corners.vertex, corners.face_normal, corners.weight,
                          corners.good, corners.smooth, crease_angle)


def _split_creases(
    v: np.ndarray, cv: np.ndarray, cfn: np.ndarray, w: np.ndarray, good: np.ndarray, smooth: np.ndarray,
    crease_angle: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nv = len(v)
    cos_half = math.cos(math.radians(crease_angle) / 2.0)
    sharp = good & (dot_rows(cfn, smooth[cv]) < cos_half - 1e-12)
    at_sharp = (np.bincount(cv[sharp], minlength=nv) > 0)[cv]
    corner_vertex = cv.copy()
    positions, normals = v, smooth
    if at_sharp.any():
        sub_cv = cv[at_sharp]
        cos_t = math.cos(math.radians(crease_angle))
        sub_n = _crease_corner_normals(sub_cv, cfn[at_sharp], w[at_sharp], nv, cos_t, smooth)
        first, inverse = group_rows(np.column_stack([sub_cv, np.rint(sub_n / _KEY_QUANTUM)]))
        corner_vertex[at_sharp] = nv + inverse
        positions = np.vstack([v, v[sub_cv[first]]])
        normals = np.vstack([smooth, sub_n[first]])
    used = np.zeros(len(positions), dtype=bool)
    used[corner_vertex] = True
    new_id = np.cumsum(used.view(np.int8), dtype=np.int64) - 1
    return positions[used], normals[used], new_id[corner_vertex].reshape(-1, 3)


def _crease_units(cv: np.ndarray, cfn: np.ndarray, nv: int) -> tuple[np.ndarray, np.ndarray]:
    quantum = np.full(len(cv), _KEY_QUANTUM)
    while True:
        key = np.column_stack([cv, np.rint(cfn / quantum[:, None])])
        first, inverse = group_rows(key)
        heavy = np.bincount(cv[first], minlength=nv)[cv] > _MAX_UNITS_PER_VERTEX
        if not heavy.any():
            return first, inverse
        quantum[heavy] *= 16.0


def _crease_corner_normals(
    cv: np.ndarray, cfn: np.ndarray, w: np.ndarray, nv: int, cos_t: float, smooth: np.ndarray
) -> np.ndarray:
    first, inverse = _crease_units(cv, cfn, nv)
    n_units = len(first)
    sums, wsums = sum_rows_by(inverse, cfn, w, n_units)
    order = np.argsort(cv[first], kind="stable")
    s_sum, s_w, s_vert = sums[order], wsums[order], cv[first][order]
    s_dir = unitize_rows(s_sum, np.zeros(n_units), np.zeros((n_units, 3)))
    counts = np.bincount(s_vert, minlength=nv)
    start = (np.cumsum(counts) - counts)[s_vert]
    k = counts[s_vert]
    bounds = np.concatenate([[0], np.cumsum(k)])
    res_sum = np.zeros((n_units, 3))
    res_w = np.zeros(n_units)
    a = 0
    while a < n_units:
        b = max(a + 1, int(np.searchsorted(bounds, bounds[a] + _PAIR_CHUNK, side="right")) - 1)
        b = min(b, n_units)
        kk = k[a:b]
        i = np.repeat(np.arange(a, b), kk)
        j = np.repeat(start[a:b], kk) + (np.arange(len(i)) - np.repeat(bounds[a:b] - bounds[a], kk))
        m = (dot_rows(s_dir[i], s_dir[j]) >= cos_t - 1e-12) | (i == j)
        wm = np.where(m, 1.0, 0.0)
        for c in range(3):
            res_sum[a:b, c] = np.bincount(i - a, weights=s_sum[j, c] * wm, minlength=b - a)
        res_w[a:b] = np.bincount(i - a, weights=s_w[j] * wm, minlength=b - a)
        a = b
    unit_normal = np.empty((n_units, 3))
    unit_normal[order] = unitize_rows(res_sum, res_w, smooth[s_vert])
    return unit_normal[inverse]
