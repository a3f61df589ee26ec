"""The lecture's scanline algorithm, literally: for each scanline ys, the values along the two
crossed edges are interpolated by y (Ia = I1 - (I1 - I2)(y1 - ys)/(y1 - y2)) and along the span by
x (Ip = Ib - (Ib - Ia)(xb - xp)/(xb - xa)), with a z-buffer. Vectorised over (triangle, scanline)
and (span, pixel) pairs.

Pixel centres are at (i + 0.5, j + 0.5) in window coordinates (y up); a pixel belongs to a
triangle when its centre lies on [y_min, y_max) and [x_left, x_right) of the span, as in GL.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from app.plan import View

TRIANGLE_CHUNK = 200_000  # rasterise this many triangles at a time (bounded memory)


def to_window(view: View, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Window coordinates (x, y, z_window) and clip w for points P (n, 3)."""
    clip = np.c_[P, np.ones(len(P))] @ view.mvp.T
    w = clip[:, 3]
    ndc = clip[:, :3] / w[:, None]
    win = np.c_[
        (ndc[:, 0] + 1) * 0.5 * view.width, (ndc[:, 1] + 1) * 0.5 * view.height, (ndc[:, 2] + 1) * 0.5
    ]
    return win, w


def _lerp(a: np.ndarray, b: np.ndarray, num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """The lecture's edge/span form: a - (a - b) * num / den, broadcasting attributes."""
    return a - (a - b) * (num / den)[:, None]


def rasterize(win: np.ndarray, attrs: np.ndarray, width: int, height: int):
    """Scanline-rasterise triangles. win: (F, 3, 3) window coords per corner; attrs: (F, 3, k).

    Returns (tri, pixel index y*width + x, window z, interpolated attributes) for every
    covered (triangle, pixel) fragment, before the depth test.
    """
    order = np.argsort(win[:, :, 1], axis=1, kind="stable")
    win = np.take_along_axis(win, order[:, :, None], axis=1)
    attrs = np.take_along_axis(attrs, order[:, :, None], axis=1)
    y0, y2 = win[:, 0, 1], win[:, 2, 1]
    first = np.clip(np.ceil(y0 - 0.5), 0, height).astype(np.int64)
    last = np.clip(np.ceil(y2 - 0.5), 0, height).astype(np.int64)  # exclusive
    rows = np.maximum(last - first, 0)
    rows[y2 <= y0] = 0
    tri = np.repeat(np.arange(len(win)), rows)
    if tri.size == 0:
        return (np.zeros(0, np.int64),) * 2 + (np.zeros(0), np.zeros((0, attrs.shape[2])))
    row = np.arange(tri.size) - np.repeat(np.cumsum(rows) - rows, rows) + first[tri]
    ys = row + 0.5
    v = win[tri]
    a = attrs[tri]
    # edge 1-3 (the long edge) and the short edge crossed at ys
    xa = _lerp(v[:, 0, :1], v[:, 2, :1], v[:, 0, 1] - ys, v[:, 0, 1] - v[:, 2, 1])[:, 0]
    Ia = _lerp(
        np.c_[v[:, 0, 2:3], a[:, 0]], np.c_[v[:, 2, 2:3], a[:, 2]], v[:, 0, 1] - ys, v[:, 0, 1] - v[:, 2, 1]
    )
    upper = ys >= v[:, 1, 1]
    s0 = np.where(upper, 1, 0)
    s1 = np.where(upper, 2, 1)
    idx = np.arange(tri.size)
    ys0, ys1 = v[idx, s0, 1], v[idx, s1, 1]
    xb = _lerp(v[idx, s0, :1], v[idx, s1, :1], ys0 - ys, ys0 - ys1)[:, 0]
    Ib = _lerp(np.c_[v[idx, s0, 2:3], a[idx, s0]], np.c_[v[idx, s1, 2:3], a[idx, s1]], ys0 - ys, ys0 - ys1)
    left, right = np.minimum(xa, xb), np.maximum(xa, xb)
    x_first = np.clip(np.ceil(left - 0.5), 0, width).astype(np.int64)
    x_last = np.clip(np.ceil(right - 0.5), 0, width).astype(np.int64)
    count = np.maximum(x_last - x_first, 0)
    span = np.repeat(np.arange(tri.size), count)
    xp = np.arange(span.size) - np.repeat(np.cumsum(count) - count, count) + x_first[span] + 0.5
    Ip = _lerp(Ib[span], Ia[span], xb[span] - xp, xb[span] - xa[span])
    pixel = row[span] * width + (xp - 0.5).astype(np.int64)
    return tri[span], pixel, Ip[:, 0], Ip[:, 1:]


def _resolve_depth(tri, pixel, z, values, width, height, k):
    """Keep the nearest fragment per pixel (GL_LESS, earliest triangle wins ties)."""
    order = np.lexsort((tri, z, pixel))
    pixel, z, values, tri = pixel[order], z[order], values[order], tri[order]
    keep = np.r_[True, pixel[1:] != pixel[:-1]]
    image = np.zeros((height * width, k))
    depth = np.full(height * width, np.inf)
    winner = np.full(height * width, -1)
    image[pixel[keep]] = values[keep]
    depth[pixel[keep]] = z[keep]
    winner[pixel[keep]] = tri[keep]
    return image, depth, winner


def rasterize_chunks(win: np.ndarray, attrs: np.ndarray, width: int, height: int,
                     keep: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None):
    """Rasterise and depth-resolve in chunks of triangles; earlier triangles win depth ties.
    ``keep(triangle, attributes)``: which fragments are drawn (a discard before the depth test)."""
    k = attrs.shape[2] + 1
    image, depth, winner = (
        np.zeros((height * width, k - 1)),
        np.full(height * width, np.inf),
        np.full(height * width, -1),
    )
    for start in range(0, len(win), TRIANGLE_CHUNK):
        stop = start + TRIANGLE_CHUNK
        tri, pixel, z, values = rasterize(win[start:stop], attrs[start:stop], width, height)
        if keep is not None:
            kept = keep(tri + start, values)
            tri, pixel, z, values = tri[kept], pixel[kept], z[kept], values[kept]
        if len(tri) == 0:  # nothing of this chunk is drawn
            continue
        part, part_depth, part_winner = _resolve_depth(tri, pixel, z, values, width, height, k - 1)
        closer = part_depth < depth
        image[closer], depth[closer], winner[closer] = (
            part[closer],
            part_depth[closer],
            part_winner[closer] + start,
        )
    return image, depth, winner
