"""Tone mapping of float intensities (which may exceed 1) and quantisation to 8 or 16 bits.

Input: straight (not premultiplied) linear RGB and a coverage alpha in [0, 1], top row first.
clamp: min(I, 1) per channel; normalize: I / max over covered pixels (an all-black image stays
black); log: log(1 + k I/W) / log(1 + k), W = ``log_white`` (1 by default, or the image maximum).
The background is composited after tone mapping, in linear light; sRGB output encodes the
composite (the straight colour where the output keeps an alpha channel).
"""

from __future__ import annotations

import numpy as np

from app.scene import Output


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
    a = np.clip(alpha.astype(np.float64), 0.0, 1.0)[..., None]
    if output.transparent:  # straight colour (encoded where sRGB) and a linear coverage alpha
        return np.concatenate([srgb_encode(mapped) if output.srgb else mapped, a], axis=2)
    # composited in linear light, then encoded: a half-covered white pixel over black is sRGB(0.5),
    # as an sRGB8 target's resolve gives it (encoding first darkens every silhouette)
    composited = mapped * a + np.asarray(output.background, dtype=np.float64) * (1.0 - a)
    return srgb_encode(composited) if output.srgb else composited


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


def plain_8bit(output: Output) -> bool:
    """The default output: tone clamp (or fit, which is clamp after scaling the coefficients), 8
    bits, black background, no sRGB, no alpha channel (the case ``clamp_to_8bit`` and the
    renderer's GPU read back are for)."""
    return (
        output.tone in ("clamp", "fit")
        and output.bits == 8
        and not (output.srgb or output.transparent or any(output.background))
    )


def unpremultiply(rgba: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Premultiplied float32 RGBA (..., 4) -> straight RGB (0 where uncovered) and alpha."""
    alpha = np.ascontiguousarray(rgba[..., 3])
    rgb = np.zeros((*rgba.shape[:-1], 3), dtype=np.float32)
    # in one pass (boolean-mask gathers copy every pixel twice)
    np.divide(rgba[..., :3], alpha[..., None], out=rgb, where=alpha[..., None] > 0)
    return rgb, alpha


_HALF_MARGIN = 2.0**-15  # > the float32 rounding error of x * 255 for x in [0, 1] (<= 2**-17)


def clamp_to_8bit(rgb: np.ndarray, alpha: np.ndarray, output: Output) -> np.ndarray:
    """``quantize(tone_map(rgb, alpha, output), 8)`` bit for bit, for tone "clamp" on a black
    background without sRGB or an alpha channel (the default), at float32 speed.

    Opaque and empty pixels: rint(clip(x) * a * 255) in float32 equals the float64 result
    except where the product lies within float32 rounding (<= 2**-17) of a half-integer; those,
    the partly covered pixels and NaN take the float64 path."""
    height, width = alpha.shape
    a = np.clip(alpha, 0.0, 1.0)
    y = np.clip(rgb, 0.0, 1.0)
    y *= a[..., None]  # exact where a is 0 or 1; other pixels are redone
    y *= np.float32(255.0)
    q = np.rint(y)
    np.subtract(y, q, out=y)
    np.abs(y, out=y)  # |x * 255 - nearest integer| <= 0.5; unsure next to 0.5 (or NaN)
    unsure = ~(y < 0.5 - _HALF_MARGIN)
    with np.errstate(invalid="ignore"):  # NaN casts to anything: those pixels are redone
        out = q.astype(np.uint8)
    redo = np.flatnonzero((a > 0.0) & (a < 1.0) | unsure[..., 0] | unsure[..., 1] | unsure[..., 2])
    if redo.size:
        flat_rgb, flat_alpha = rgb.reshape(-1, 3), alpha.reshape(-1)
        fixed = quantize(tone_map(flat_rgb[redo][None], flat_alpha[redo][None], output), 8)[0]
        out.reshape(-1, 3)[redo] = fixed
    return out
