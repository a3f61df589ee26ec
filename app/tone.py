"""Tone mapping of float intensities (which may exceed 1) and quantisation to 8 or 16 bits.

Input: straight (not premultiplied) linear RGB and a coverage alpha in [0, 1], top row first.
clamp: min(I, 1) per channel; normalize: I / max over covered pixels (an all-black image stays
black); log: log(1 + k I/W) / log(1 + k), W = ``log_white`` (1 by default, or the image maximum).
The background is composited after tone mapping.
"""

from __future__ import annotations

import numpy as np

from .scene import Output


def tone_map(rgb: np.ndarray, alpha: np.ndarray, output: Output) -> np.ndarray:
    """Float image in [0, 1], (H, W, 3) or (H, W, 4) with ``output.transparent``."""
    rgb = np.maximum(rgb.astype(np.float64), 0.0)
    if output.tone == "normalize":
        peak = _peak(rgb, alpha)
        mapped = rgb / peak if peak > 0.0 else rgb
    elif output.tone == "log":
        white = _peak(rgb, alpha) if output.log_white == "max" else float(output.log_white)
        scaled = rgb / white if white > 0.0 else rgb
        mapped = np.log1p(output.log_k * scaled) / np.log1p(output.log_k)
    else:
        mapped = rgb
    mapped = np.clip(mapped, 0.0, 1.0)
    if output.srgb:
        mapped = srgb_encode(mapped)
    a = np.clip(alpha.astype(np.float64), 0.0, 1.0)[..., None]
    if output.transparent:
        return np.concatenate([mapped, a], axis=2)
    background = np.asarray(output.background, dtype=np.float64)
    if output.srgb:
        background = srgb_encode(background)
    return mapped * a + background * (1.0 - a)


def _peak(rgb: np.ndarray, alpha: np.ndarray) -> float:
    """The largest channel value over covered pixels (0 for an empty image)."""
    covered = alpha > 0
    return float(rgb[covered].max()) if covered.any() else 0.0


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    return np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * np.power(linear, 1 / 2.4) - 0.055)


def quantize(image: np.ndarray, bits: int) -> np.ndarray:
    """[0, 1] floats -> uint8 or uint16, rounding to nearest."""
    top = 255.0 if bits == 8 else 65535.0
    values = np.rint(np.clip(image, 0.0, 1.0) * top)
    return values.astype(np.uint8 if bits == 8 else np.uint16)
