"""Face and vertex normals in vectorised numpy (never trimesh's per-vertex Python fallback).

Vertex normals follow the lecture: the average of the normals of the faces around a vertex
("mean"), plus area- and angle-weighted variants, and a crease angle that keeps hard edges hard by
splitting vertices. Degenerate faces contribute nothing and no result is ever NaN/Inf or non-unit.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np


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
_CANCEL_REL = 1e-9  # |sum of weighted normals| <= this * sum of weights: normals cancel
_PAIR_CHUNK = 1 << 20  # unit pairs evaluated per step of the crease computation
_MAX_UNITS_PER_VERTEX = 1024  # distinct normals at one vertex before they are bucketed coarser
_KEY_QUANTUM = 1e-9  # normals closer than this (per component) count as equal

_MIX = np.uint64(0x9E3779B97F4A7C15)
_SHIFT = np.uint64(31)


def group_rows(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group identical rows: returns (first, inverse) with rows[first][inverse] == rows.

    Groups are numbered in order of first occurrence. Hash-and-sort instead of np.unique(axis=0)
    (several times faster); rows are compared exactly, so distinct rows are never merged (a hash
    collision can at worst leave a duplicate unmerged). Floats: -0.0 equals 0.0.
    """
    a = np.asarray(rows)
    n = len(a)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if a.dtype.kind == "f":
        a = a.astype(np.float64) + 0.0
    else:
        a = a.astype(np.int64)
    bits = np.ascontiguousarray(a).reshape(n, -1).view(np.uint64)
    h = np.full(n, 0x243F6A8885A308D3, dtype=np.uint64)
    for col in bits.T:
        h ^= col
        h *= _MIX
        h ^= h >> _SHIFT
    order = np.argsort(h)
    hs = h[order]
    new = np.empty(n, dtype=bool)
    new[0] = True
    np.not_equal(hs[1:], hs[:-1], out=new[1:])
    for col in bits.T:  # column-wise gathers are much faster than gathering whole rows
        cs = np.take(col, order)
        new[1:] |= cs[1:] != cs[:-1]
    first = np.minimum.reduceat(order, np.flatnonzero(new))  # first occurrence of each group
    rank = np.argsort(first)
    remap = np.empty_like(rank)
    remap[rank] = np.arange(len(rank))
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = remap[np.cumsum(new.view(np.int8), dtype=np.int64) - 1]
    return first[rank], inverse


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (F, 3) and areas (F,). A degenerate face gets normal (0,0,0), area 0."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    p0 = v[f[:, 0]]
    e1 = v[f[:, 1]] - p0
    e2 = v[f[:, 2]] - p0
    c = np.cross(e1, e2)
    length = np.sqrt(_dot(c, c))
    scale = np.sqrt(_dot(e1, e1) * _dot(e2, e2))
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
    dots = -np.column_stack([_dot(e0, e2), _dot(e1, e0), _dot(e2, e1)])
    angles = np.arctan2(np.repeat(2.0 * areas[:, None], 3, axis=1), dots)
    return np.where(ok[:, None], angles, 0.0)


def _unitize(s: np.ndarray, wsum: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """s / |s| per row; the fallback row where |s| is ~0 relative to the summed weights."""
    length = np.sqrt(_dot(s, s))
    ok = np.isfinite(length) & (length > 0) & (length > _CANCEL_REL * wsum)
    unit = s / np.where(ok, length, 1.0)[:, None]
    return np.where(ok[:, None], unit, fallback)


def _sum_by(index: np.ndarray, fn: np.ndarray, w: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """Sum w*fn (rows of fn, weights w) into `size` bins by index; also the summed weights."""
    s = np.empty((size, 3))
    for k in range(3):
        s[:, k] = np.bincount(index, weights=fn[:, k] * w, minlength=size)
    return s, np.bincount(index, weights=w, minlength=size)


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
    vertices are split along hard edges. Normals stored in the file are returned as they are unless
    recompute is true (a file's normals already say which edges are hard: DESIGN.md §3). Without a
    crease angle V' == V.
    """
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting must be one of {', '.join(WEIGHTINGS)}, not {weighting!r}")
    if crease_angle is not None and not (math.isfinite(crease_angle) and crease_angle >= 0):
        raise ValueError("crease_angle must be a finite number of degrees >= 0")
    v, f = mesh.vertices, mesh.faces
    if mesh.normals is not None and not recompute:  # the file's own normals, as they are
        return v, mesh.normals, f
    nv = len(v)
    fn, areas = face_normals(v, f)
    w = _corner_weights(v, f, areas, weighting).ravel()
    cv = f.ravel()
    cf = np.repeat(np.arange(len(f)), 3)
    cfn = fn[cf]  # (3F, 3) normal of each corner's face
    # fallback: the normal of some adjacent non-degenerate face, else +z
    fallback = np.tile([0.0, 0.0, 1.0], (nv, 1))
    good = areas[cf] > 0
    fallback[cv[good]] = cfn[good]
    smooth = _unitize(*_sum_by(cv, cfn, w, nv), fallback)
    if crease_angle is None or crease_angle >= 180.0:
        return v, smooth, f
    return _split_creases(v, cv, cfn, w, areas[cf] > 0, smooth, crease_angle)


def _split_creases(
    v: np.ndarray, cv: np.ndarray, cfn: np.ndarray, w: np.ndarray, good: np.ndarray, smooth: np.ndarray,
    crease_angle: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices whose face normals all lie within crease/2 of the smooth normal are smooth (every
    pair is then within the crease); only the others go through the pairwise computation and are
    split into one vertex per distinct resulting normal. Unreferenced vertices are dropped."""
    nv = len(v)
    cos_half = math.cos(math.radians(crease_angle) / 2.0)
    sharp = good & (_dot(cfn, smooth[cv]) < cos_half - 1e-12)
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
    """Group corners into units (same vertex, same face normal). Vertices with more distinct
    normals than _MAX_UNITS_PER_VERTEX have their normals bucketed coarser (bounded cost)."""
    quantum = np.full(len(cv), _KEY_QUANTUM)
    while True:
        key = np.column_stack([cv, np.rint(cfn / quantum[:, None])])
        first, inverse = group_rows(key)
        heavy = np.bincount(cv[first], minlength=nv)[cv] > _MAX_UNITS_PER_VERTEX
        if not heavy.any():
            return first, inverse
        quantum[heavy] *= 16.0  # reaches > 2 (at most 27 buckets) after a few rounds


def _crease_corner_normals(
    cv: np.ndarray, cfn: np.ndarray, w: np.ndarray, nv: int, cos_t: float, smooth: np.ndarray
) -> np.ndarray:
    """Normal of every corner: weighted sum over the units of its vertex within the crease."""
    first, inverse = _crease_units(cv, cfn, nv)
    n_units = len(first)
    sums, wsums = _sum_by(inverse, cfn, w, n_units)
    order = np.argsort(cv[first], kind="stable")  # units sorted by vertex
    s_sum, s_w, s_vert = sums[order], wsums[order], cv[first][order]
    s_dir = _unitize(s_sum, np.zeros(n_units), np.zeros((n_units, 3)))
    counts = np.bincount(s_vert, minlength=nv)
    start = (np.cumsum(counts) - counts)[s_vert]  # first sorted unit of the same vertex
    k = counts[s_vert]  # partners of each unit (itself included)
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
        m = (_dot(s_dir[i], s_dir[j]) >= cos_t - 1e-12) | (i == j)
        wm = np.where(m, 1.0, 0.0)
        for c in range(3):
            res_sum[a:b, c] = np.bincount(i - a, weights=s_sum[j, c] * wm, minlength=b - a)
        res_w[a:b] = np.bincount(i - a, weights=s_w[j] * wm, minlength=b - a)
        a = b
    unit_normal = np.empty((n_units, 3))
    unit_normal[order] = _unitize(res_sum, res_w, smooth[s_vert])
    return unit_normal[inverse]
