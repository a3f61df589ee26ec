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

    Groups are numbered in order of first occurrence; rows are compared exactly (bit patterns;
    -0.0 equals 0.0), so distinct rows are never merged and equal ones always are. Instead of
    np.unique(axis=0) (a lexicographic sort of whole rows): a 64-bit hash per row, one value sort
    of (hash prefix, index) packed into an int64 (numpy's SIMD sort; several times faster than an
    argsort), a scan of neighbours, and an exact re-sort of the rare runs whose prefixes collide.
    float32 rows (binary STL) are hashed as 32-bit words, without a float64 copy.
    """
    a = np.asarray(rows)
    n = len(a)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if a.dtype.kind == "f":
        a = a + a.dtype.type(0.0)  # -0.0 -> 0.0 (a copy, in the rows' own precision)
        word = np.uint32 if a.dtype.itemsize == 4 else np.uint64
    else:
        a, word = a.astype(np.int64), np.uint64
    flat = np.ascontiguousarray(a).reshape(n, -1)
    cols = [np.ascontiguousarray(flat[:, k]).view(word) for k in range(flat.shape[1])]
    h = np.full(n, 0x243F6A8885A308D3, dtype=np.uint64)
    for col in cols:
        np.bitwise_xor(h, col, out=h)
        h *= _MIX
        h ^= h >> _SHIFT
    bits = int(n).bit_length()
    packed = ((h >> np.uint64(bits)) << np.uint64(bits)).view(np.int64) ^ np.arange(n, dtype=np.int64)
    packed.sort()  # signed order is fine: only equal prefixes need to be adjacent
    order = packed & ((1 << bits) - 1)
    prefix_same = (packed[1:] >> bits) == (packed[:-1] >> bits)
    differs = _neighbours_differ(cols, order)
    if (prefix_same & differs).any():  # different rows share a prefix: sort those runs exactly
        _sort_runs_exactly(order, prefix_same, differs, cols)
        differs = _neighbours_differ(cols, order)
    new = np.empty(n, dtype=bool)
    new[0] = True
    np.logical_or(~prefix_same, differs, out=new[1:])
    first = np.minimum.reduceat(order, np.flatnonzero(new))  # first occurrence of each group
    is_first = np.zeros(n, dtype=bool)
    is_first[first] = True
    rank = (np.cumsum(is_first, dtype=np.int64) - 1)[first]  # groups by first occurrence
    inverse = np.empty(n, dtype=np.int64)
    inverse[order] = rank[np.cumsum(new, dtype=np.int64) - 1]
    return np.flatnonzero(is_first), inverse


def _neighbours_differ(cols: list[np.ndarray], order: np.ndarray) -> np.ndarray:
    """(n-1,) bool: the row at sorted position i+1 differs from the one at i."""
    differs = np.zeros(len(order) - 1, dtype=bool)
    for col in cols:  # column-wise gathers are much faster than gathering whole rows
        sorted_col = np.take(col, order)
        differs |= sorted_col[1:] != sorted_col[:-1]
    return differs


def _sort_runs_exactly(order: np.ndarray, prefix_same: np.ndarray, differs: np.ndarray,
                       cols: list[np.ndarray]) -> None:
    """Re-sort, in place, the runs of equal hash prefix that hold different rows, by the rows."""
    run = np.cumsum(np.r_[True, ~prefix_same]) - 1
    bad = np.zeros(int(run[-1]) + 1, dtype=bool)
    bad[run[1:][prefix_same & differs]] = True
    at = np.flatnonzero(bad[run])
    members = order[at]
    keys = [col[members] for col in reversed(cols)] + [run[at]]
    order[at] = members[np.lexsort(keys)]
