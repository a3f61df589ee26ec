"""Crease normals in linear time and memory (issue 21): Facet's fan rule, computed by a sort and a
scan instead of every pair of faces at once.

The rule (docs/crease-angle.md): a corner's normal is the weighted sum of the normals of the faces
around its vertex whose normals lie within the crease angle of its own face's normal
(``dot >= cos(crease) - 1e-12``). Vertices whose face normals all lie within crease/2 of the smooth
normal keep it (every pair is then within the crease). The corners of the other vertices are
sorted by vertex (one value sort, ``sort_order``); vertices with the same number of units are laid
out as the columns of (width, m) arrays and their pairs visited diagonal by diagonal (unit p with
p + d, d = 1 .. width - 1) on contiguous slices, at most ``_CHUNK`` units at a time, so the work is
k(k - 1)/2 pair tests per vertex of k units (vertices of more than 16 units are padded to a power of
two: under 4x that) and the scan's temporaries stay near 5 MB. A vertex of more than
``HEAVY_CORNERS`` corners (a cone's apex) has its face normals bucketed first (equal normals to
1e-9, coarser by 4x until at most ``MAX_BUCKETS`` buckets remain), and the scan runs over its
buckets: at most MAX_BUCKETS²/2 pair tests per such vertex, so at most
MAX_BUCKETS²/(2·HEAVY_CORNERS) = 512 per corner whatever the fan. Corners of one vertex with equal
resulting normals (to 1e-9) share a vertex.

When nearly every edge is a crease (``FACES_SHARE``: 90 % of the corners at vertices that need
splitting and 90 % of the edges between two faces creases), the mesh is drawn as its faces: one
vertex per corner with its face's normal, no splitting computed at all (``drawn_as_faces``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.mesh.vector_rows import CANCEL_REL, dot_rows, group_rows, sum_rows_by, unitize_rows

HEAVY_CORNERS = 64  # corners at one vertex above which its normals are bucketed
MAX_BUCKETS = 256  # buckets of normals at one heavy vertex at most
FACES_SHARE = 0.9  # share of creased edges (and of corners at split vertices): drawn as faces
_KEY_QUANTUM = 1e-9  # normals closer than this (per component) count as equal
_COARSER = 4.0  # bucket growth per round at a heavy vertex
_TIE = 1e-12  # faces meeting at exactly the crease angle are smooth (cos >= cos_t - _TIE)
_CHUNK = 1 << 14  # units (padded) per scan step, whole vertices: its temporaries stay near 5 MB


@dataclass(frozen=True)
class Corners:
    """The corners of a mesh (face-major, 3 per face) with what the crease needs of them."""

    vertex: np.ndarray  # (3F,) int64 vertex of each corner
    face_normal: np.ndarray  # (3F, 3) unit normal of the corner's face, 0 if degenerate
    weight: np.ndarray  # (3F,) weight of the face at this corner (mean/area/angle)
    good: np.ndarray  # (3F,) bool: the face is not degenerate
    smooth: np.ndarray  # (V, 3) unit smooth vertex normals


def drawn_as_faces(positions: np.ndarray, faces: np.ndarray) -> bool:
    """True when every corner has a vertex of its own (split_creases drew the mesh as its faces)."""
    return len(faces) > 0 and len(positions) == faces.size


def crease_edge_share(faces: np.ndarray, face_normal: np.ndarray, good: np.ndarray, cos_t: float) -> float:
    """Share of the edges between two non-degenerate faces whose dihedral angle exceeds the
    crease (``dot < cos_t - 1e-12``, signed as the fan rule compares); 0 when there are none.
    face_normal and good are per corner (3 per face). One sort of the 3F edge keys (packed with
    their index where both fit in 63 bits) and a scan of neighbours."""
    f = np.asarray(faces, dtype=np.int64)
    a, b = f.ravel(), f[:, [1, 2, 0]].ravel()
    key = np.minimum(a, b)
    key *= int(f.max()) + 1
    key += np.maximum(a, b)
    order = sort_order(key)
    sorted_key = key[order]
    same = sorted_key[1:] == sorted_key[:-1]
    left, right = order[:-1][same], order[1:][same]  # corners; a face's normal is at each of its corners
    valid = good[left] & good[right]
    if not valid.any():
        return 0.0
    dot = dot_rows(face_normal[left[valid]], face_normal[right[valid]])
    return float(np.count_nonzero(dot < cos_t - _TIE)) / float(dot.size)


def split_creases(
    v: np.ndarray, corners: Corners, crease_angle: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions, normals, faces) with vertices split along creases; unreferenced vertices dropped."""
    cv, cfn, smooth = corners.vertex, corners.face_normal, corners.smooth
    cos_t = math.cos(math.radians(crease_angle))
    at_sharp = _at_sharp_vertices(corners, math.cos(math.radians(crease_angle) / 2.0), len(v))
    share = float(at_sharp.mean()) if len(cv) else 0.0
    if share >= FACES_SHARE and crease_edge_share(cv.reshape(-1, 3), cfn, corners.good, cos_t) >= FACES_SHARE:
        normals = np.where(corners.good[:, None], cfn, smooth[cv])
        return v[cv], normals, np.arange(len(cv), dtype=np.int64).reshape(-1, 3)
    sub = np.flatnonzero(at_sharp)
    kept = np.zeros(len(v), dtype=bool)
    kept[cv[~at_sharp]] = True  # vertices still referenced as they are
    new_id = np.cumsum(kept, dtype=np.int64) - 1
    corner_vertex = new_id[cv]
    if not sub.size:
        return v[kept], smooth[kept], corner_vertex.reshape(-1, 3)
    first, new_normals, new_vertex, _ = fan_normals(cv, cfn, corners.weight, smooth, cos_t, sub)
    corner_vertex[sub] = int(kept.sum()) + new_vertex
    positions = np.concatenate([v[kept], v[cv[sub[first]]]])
    normals = np.concatenate([smooth[kept], new_normals])
    return positions, normals, corner_vertex.reshape(-1, 3)


def _at_sharp_vertices(corners: Corners, cos_half: float, nv: int) -> np.ndarray:
    """(3F,) bool: the corner's vertex has a face beyond crease/2 of its smooth normal (in steps
    of _CHUNK corners, so no (3F, 3) temporary)."""
    cv, cfn = corners.vertex, corners.face_normal
    sharp = np.empty(len(cv), dtype=bool)
    for start in range(0, len(cv), 4 * _CHUNK):
        part = slice(start, start + 4 * _CHUNK)
        sharp[part] = dot_rows(cfn[part], corners.smooth[cv[part]]) < cos_half - _TIE
    sharp &= corners.good
    return (np.bincount(cv[sharp], minlength=nv) > 0)[cv]


def fan_normals(
    cv: np.ndarray, cfn: np.ndarray, w: np.ndarray, smooth: np.ndarray, cos_t: float, sub: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The fan rule at the corners ``sub`` (indices into cv/cfn/w, whole vertices). Corners of one
    vertex with equal normals (to 1e-9) share a new vertex. Returns (first (G,): a corner of each
    new vertex, as a position in ``sub``; normals (G, 3); new vertex of each corner (n,); pair tests)."""
    units, unit_of = _buckets(cv[sub], cfn, sub)
    if len(units) == len(sub):  # every corner its own unit: its face normal and weight
        fan = _Fan(cv, cfn, None, w, smooth, sub, units)
    else:
        sums, wsums = sum_rows_by(unit_of, cfn[sub], w[sub], len(units))
        direction = unitize_rows(sums, np.zeros(len(units)), np.zeros((len(units), 3)))
        fan = _Fan(cv[sub[units]], direction, sums, wsums, smooth, np.arange(len(units)), units)
    order = sort_order(fan.vertex[fan.index])
    sorted_vertex = fan.vertex[fan.index[order]]
    starts = np.flatnonzero(np.r_[True, sorted_vertex[1:] != sorted_vertex[:-1]])
    lengths = np.diff(np.r_[starts, len(order)])
    # vertices of up to 16 units in bands of their own count, bigger ones padded to a power of two
    widths = np.where(lengths <= 16, lengths, 1 << np.ceil(np.log2(np.maximum(lengths, 1))).astype(np.int64))
    tests = 0
    for width in np.unique(widths).tolist():
        band = np.flatnonzero(widths == width)
        step = max(1, _CHUNK // width)
        for at in range(0, len(band), step):
            tests += fan.scan(order, starts[band[at:at + step]], lengths[band[at:at + step]], width, cos_t)
    first_rows, normals = np.concatenate(fan.first_rows), np.concatenate(fan.normals)
    return first_rows, normals, fan.new_vertex if len(units) == len(sub) else fan.new_vertex[unit_of], tests


class _Fan:
    """Units (a corner, or a bucket of equal normals at a heavy vertex) and their results. A scan
    takes vertices of about the same unit count as rows of a 2-D array and visits the pairs of
    each row diagonal by diagonal, (p, p + d) for d = 1 .. width - 1, with slices instead of
    gathers: k(k - 1)/2 tests per vertex of k units, at most _CHUNK units at a time."""

    def __init__(self, vertex: np.ndarray, direction: np.ndarray, sums: np.ndarray | None,
                 weights: np.ndarray, smooth: np.ndarray, index: np.ndarray, units: np.ndarray):
        self.vertex, self.direction, self.sums, self.weights = vertex, direction, sums, weights
        self.smooth, self.index, self.units = smooth, index, units  # unit -> row of the arrays, -> corner
        self.new_vertex = np.empty(len(index), dtype=np.int64)
        self.first_rows: list[np.ndarray] = [np.zeros(0, dtype=np.int64)]
        self.normals: list[np.ndarray] = [np.zeros((0, 3))]
        self.count = 0

    def scan(
        self, order: np.ndarray, starts: np.ndarray, lengths: np.ndarray, width: int, cos_t: float
    ) -> int:
        """Results for m vertices (their units at ``order[starts : starts + lengths]``), laid out
        as (width, m) with zero padding (a zero unit adds nothing); returns the pair tests."""
        m = len(starts)
        column = np.arange(width)[:, None]
        valid = column < lengths
        sel = order[starts + np.minimum(column, lengths - 1)]  # (width, m) units, vertex by column
        rows = self.index[sel]
        direction = self.direction[rows]  # (width, m, 3)
        x, y, z = (direction[..., c] * valid for c in range(3))
        w = self.weights[rows] * valid
        if self.sums is None:
            own = np.stack([x * w, y * w, z * w, w])  # (4, width, m)
        else:
            sums = self.sums[rows]
            own = np.stack([*(sums[..., c] * valid for c in range(3)), w])
        acc = own.copy()  # itself included
        for d in range(1, width):
            dot = x[:-d] * x[d:]
            dot += y[:-d] * y[d:]
            dot += z[:-d] * z[d:]
            close = dot >= cos_t - _TIE
            acc[:, :-d] += own[:, d:] * close
            acc[:, d:] += own[:, :-d] * close
        nx, ny, nz = self._unit(acc, valid, rows)
        first = _first_equal([np.rint(c / _KEY_QUANTUM) for c in (nx, ny, nz)], valid)
        is_first = (first == column) & valid
        ids = np.cumsum(is_first.ravel()) - 1
        self.new_vertex[sel[valid]] = self.count + ids[(first * m + np.arange(m))[valid]]
        self.first_rows.append(self.units[sel[is_first]])
        self.normals.append(np.column_stack([nx[is_first], ny[is_first], nz[is_first]]))
        self.count += int(np.count_nonzero(is_first))
        return int(np.sum(lengths * (lengths - 1)) // 2)


    def _unit(self, acc: np.ndarray, valid: np.ndarray, rows: np.ndarray) -> list[np.ndarray]:
        """acc (4, width, m) -> unit sums (3 x (width, m)); the smooth normal where they cancel
        (unitize_rows's rule, column by column)."""
        ax, ay, az, aw = acc
        length = np.sqrt(ax * ax + ay * ay + az * az)
        ok = np.isfinite(length) & (length > 0) & (length > CANCEL_REL * aw)
        safe = np.where(ok, length, 1.0)
        unit = [ax / safe, ay / safe, az / safe]
        bad = valid & ~ok
        if bad.any():
            fallback = self.smooth[self.vertex[rows[bad]]]
            for c in range(3):
                unit[c][bad] = fallback[:, c]
        return unit


def _first_equal(keys: list[np.ndarray], valid: np.ndarray) -> np.ndarray:
    """(width, m): per unit, the row of the first unit of its vertex (column) with equal keys
    (3 x (width, m)) (its own row when none before)."""
    kx, ky, kz = keys
    first = np.broadcast_to(np.arange(valid.shape[0])[:, None], valid.shape).copy()
    for d in range(1, valid.shape[0]):  # the largest d last: the first row wins
        same = (kx[:-d] == kx[d:]) & (ky[:-d] == ky[d:]) & (kz[:-d] == kz[d:]) & valid[d:]
        np.copyto(first[d:], first[:-d], where=same)
    return first


def _buckets(sub_vertex: np.ndarray, cfn: np.ndarray, sub: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first corner of each unit, unit of each corner), positions in ``sub``. At light vertices
    every corner is its own unit; at heavy ones corners with equal normals (to the vertex's
    quantum) share one."""
    n = len(sub)
    counts = np.bincount(sub_vertex)
    heavy = np.flatnonzero(counts[sub_vertex] > HEAVY_CORNERS)
    unit_of = np.arange(n, dtype=np.int64)
    if heavy.size == 0:
        return unit_of, unit_of
    heavy_vertex, heavy_normal = sub_vertex[heavy], cfn[sub[heavy]]
    quantum = np.full(heavy.size, _KEY_QUANTUM)
    while True:
        first, inverse = group_rows(np.column_stack([heavy_vertex, np.rint(heavy_normal / quantum[:, None])]))
        coarse = np.bincount(heavy_vertex[first], minlength=len(counts))[heavy_vertex] > MAX_BUCKETS
        if not coarse.any():
            break
        quantum[coarse] *= _COARSER  # reaches > 2 (at most 27 buckets) within 20 rounds
    unit_of[heavy] = heavy[first][inverse]  # a heavy corner's unit: the first corner of its bucket
    keep = unit_of == np.arange(n)
    return np.flatnonzero(keep), (np.cumsum(keep) - 1)[unit_of]


def sort_order(keys: np.ndarray) -> np.ndarray:
    """argsort of non-negative integer keys, by one value sort of (key << bits | index): numpy's
    SIMD sort of values is several times faster than its argsort. Ties keep index order."""
    n = len(keys)
    bits = max(1, int(n).bit_length())
    if n == 0 or int(keys.max()).bit_length() + bits > 63:
        return np.argsort(keys, kind="stable")
    packed = (keys.astype(np.int64) << bits) | np.arange(n, dtype=np.int64)
    packed.sort()
    return packed & ((1 << bits) - 1)
