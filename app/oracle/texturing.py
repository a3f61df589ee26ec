"""Textures in float64: texels decoded from sRGB to linear first, then filtered as the part's
sampler says (nearest, or bilinear between the four nearest texel centres), with its wrap modes
applied to the texel indices as the OpenGL specification writes them (4.5, table 8.20). Level 0
only: the oracle's pictures magnify their textures (a minified texture is the GPU's mipmaps')."""

from __future__ import annotations

import numpy as np

from app.mesh.colors import srgb_to_linear
from app.mesh.texture import NEAREST
from app.plan.surfaces import PartTexture, SurfaceTable


def wrap_index(i: np.ndarray, size: int, mode: str) -> np.ndarray:
    """Integer texel indices wrapped: REPEAT, CLAMP_TO_EDGE or MIRRORED_REPEAT."""
    if mode == "repeat":
        return np.mod(i, size)
    if mode == "clamp":
        return np.clip(i, 0, size - 1)
    j = np.mod(i, 2 * size) - size
    return (size - 1) - np.where(j >= 0, j, -(1 + j))


def sample(part: PartTexture, uv: np.ndarray) -> np.ndarray:
    """(n, 4) linear RGB and alpha of ``part`` at texture coordinates ``uv`` (n, 2), (0, 0) the
    top-left (alpha is stored linear, as SRGB8_ALPHA8 keeps it)."""
    texels = np.concatenate([srgb_to_linear(part.texels[:, :, :3] / 255.0), part.texels[:, :, 3:] / 255.0],
                            axis=2)
    height, width = texels.shape[:2]
    sampler = part.sampler
    u, v = uv[:, 0] * width, uv[:, 1] * height
    if sampler.mag_filter == NEAREST:
        i = wrap_index(np.floor(u).astype(np.int64), width, sampler.wrap_s)
        j = wrap_index(np.floor(v).astype(np.int64), height, sampler.wrap_t)
        return np.asarray(texels[j, i])
    x, y = u - 0.5, v - 0.5
    i0, j0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    a, b = (x - i0)[:, None], (y - j0)[:, None]
    cols = [wrap_index(i0 + k, width, sampler.wrap_s) for k in (0, 1)]
    rows = [wrap_index(j0 + k, height, sampler.wrap_t) for k in (0, 1)]
    top = (1 - a) * texels[rows[0], cols[0]] + a * texels[rows[0], cols[1]]
    bottom = (1 - a) * texels[rows[1], cols[0]] + a * texels[rows[1], cols[1]]
    return np.asarray((1 - b) * top + b * bottom)


def texel_colors(table: SurfaceTable, winner: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(n, 3) the texel of Od at each covered pixel (its triangle ``winner``'s part; 1 untextured)."""
    out = np.ones((len(winner), 3))
    parts = table.face_parts[winner]
    for index, part in enumerate(table.textures):
        here = parts == index
        if part is not None and here.any():
            out[here] = sample(part, uv[here])[:, :3]
    return out


def drawn(table: SurfaceTable, tri: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """(n,) whether each fragment of triangle ``tri`` at ``uv`` passes its part's alpha cutoff
    (alphaMode MASK: opacity × texel alpha ≥ cutoff; parts without one: always)."""
    keep = np.ones(len(tri), bool)
    parts = table.face_parts[tri]
    for index, part in enumerate(table.textures):
        here = parts == index
        if part is not None and part.alpha_cutoff is not None and here.any():
            keep[here] = sample(part, uv[here])[:, 3] * part.opacity >= part.alpha_cutoff
    return keep
