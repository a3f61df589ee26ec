"""Colours as files store them, made the model's: linear RGB in [0, 1] (../shared/DESIGN.md §2).

- 8-bit and other integer colours (PLY, OFF, 3MF, STL) are sRGB-encoded display values: scaled to
  [0, 1] (``unit_colors``) and decoded to linear (``srgb_to_linear``, IEC 61966-2-1: c/12.92 up to
  0.04045, else ((c + 0.055)/1.055)^2.4). Float colours of PLY and OFF are sRGB too (display colours
  written by the same tools); glTF factors and COLOR_0, and MTL Ka/Kd/Ks, are linear already.
- ``split_color``: a colour K as k * C with k = max(K) and C = K / k, so that k * C == K exactly and
  C's largest channel is 1 (a black K gives k = 0 and no colour).
- ``color_parts``: per-corner colours (PLY/OFF vertex colours, face colours on their three corners)
  as materials: one part "colors" whose Od is white, so the corner colours are Od; triangles without
  a colour (an STL facet without a valid colour) go to a part "scene", the scene's material.
"""

from __future__ import annotations

import numpy as np

from app.common.srgb import srgb_to_linear
from app.mesh.parsed import Color, FileMaterial, ParsedMesh

__all__ = ["COLORS_PART", "SCENE_PART", "color_parts", "split_color", "srgb_to_linear", "unit_colors"]

COLORS_PART = FileMaterial("colors", (1.0, 1.0, 1.0))
SCENE_PART = FileMaterial("scene")  # a part the file gives no material: the scene's


def unit_colors(raw: np.ndarray) -> np.ndarray:
    """Stored colour channels as [0, 1] floats: integers / 255 when every value is at most 255, else
    / 65535 (16-bit); floats as they are (clipped)."""
    values = np.asarray(raw)
    if values.dtype.kind in "iub":
        top = int(values.max()) if values.size else 0
        scaled = values.astype(np.float64) / (255.0 if top <= 255 else 65535.0)
    else:
        scaled = values.astype(np.float64)
        scaled[~np.isfinite(scaled)] = 0.0
    return np.clip(scaled, 0.0, 1.0)


def split_color(values: object) -> tuple[float, Color | None]:
    """(k, C) with k * C == K: k = max(K) in [0, 1], C = K / k (None where K is black)."""
    k_rgb = np.clip(np.asarray(values, dtype=np.float64).reshape(3), 0.0, 1.0)
    k = float(k_rgb.max())
    if k <= 0.0:
        return 0.0, None
    c = k_rgb / k
    return k, (float(c[0]), float(c[1]), float(c[2]))


def color_parts(mesh: ParsedMesh, corners: np.ndarray, valid: np.ndarray | None = None) -> None:
    """Give ``mesh`` per-corner colours (F, 3, 3) linear as materials; ``valid`` (F,) marks the
    triangles that have a colour (the others take the scene's material)."""
    colors = np.asarray(corners, dtype=np.float32)
    if valid is None or bool(valid.all()):
        mesh.parts, mesh.face_parts = (COLORS_PART,), np.zeros(len(colors), np.int32)
    elif not valid.any():
        return
    else:
        mesh.parts = (COLORS_PART, SCENE_PART)
        mesh.face_parts = np.where(valid, 0, 1).astype(np.int32)
        colors = colors.copy()
        colors[~valid] = 1.0
    mesh.corner_colors = colors
