"""Row-wise vector helpers shared by the normals and the crease computation (float64 rows)."""

from __future__ import annotations

import numpy as np

CANCEL_REL = 1e-9  # |sum of weighted normals| <= this * sum of weights: normals cancel

_MIX = np.uint64(0x9E3779B97F4A7C15)
_SHIFT = np.uint64(31)


def dot_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product of each row of ``a`` with the same row of ``b``."""
    return np.einsum("ij,ij->i", a, b)


def unitize_rows(s: np.ndarray, wsum: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """s / |s| per row; the fallback row where |s| is ~0 relative to the summed weights."""
    length = np.sqrt(dot_rows(s, s))
    ok = np.isfinite(length) & (length > 0) & (length > CANCEL_REL * wsum)
    unit = s / np.where(ok, length, 1.0)[:, None]
    return np.where(ok[:, None], unit, fallback)


def sum_rows_by(
    index: np.ndarray, rows: np.ndarray, w: np.ndarray, size: int
) -> tuple[np.ndarray, np.ndarray]:
    """Sum w*rows into ``size`` bins by index (bincount per column); also the summed weights."""
    s = np.empty((size, 3))
    for k in range(3):
        s[:, k] = np.bincount(index, weights=rows[:, k] * w, minlength=size)
    return s, np.bincount(index, weights=w, minlength=size)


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
