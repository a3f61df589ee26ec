"""Tone mapping, quantisation and PNG encoding (8-bit by Pillow, 16-bit by our writer)."""

from __future__ import annotations

import numpy as np
import png as pypng

from app.image.png import decode_png, encode_png
from app.image.tone import quantize, srgb_encode, tone_map
from app.scene import Output


def test_normalize_on_all_black_stays_black() -> None:
    rgb = np.zeros((4, 4, 3), np.float32)
    out = tone_map(rgb, np.ones((4, 4), np.float32), Output(tone="normalize"))
    assert np.isfinite(out).all() and out.max() == 0.0


def test_normalize_ignores_uncovered_pixels() -> None:
    rgb = np.full((2, 2, 3), 2.0, np.float32)
    alpha = np.array([[1, 1], [1, 0]], np.float32)
    rgb[1, 1] = 100.0  # uncovered: must not set the scale
    out = tone_map(rgb, alpha, Output(tone="normalize"))
    np.testing.assert_allclose(out[0, 0], 1.0)


def test_srgb_composites_coverage_in_linear_light() -> None:
    """A half-covered white pixel over black is sRGB(0.5) = 188/255, not 0.5 · sRGB(1) = 128/255
    (encoding before compositing darkens every silhouette); over a blue background the linear mix
    is encoded; a transparent output keeps the straight colour, encoded, and a linear alpha."""
    rgb = np.ones((1, 3, 3), np.float32)
    alpha = np.array([[0.0, 0.5, 1.0]], np.float32)
    out = tone_map(rgb, alpha, Output(srgb=True))
    assert quantize(out, 8)[0, :, 0].tolist() == [0, 188, 255]
    blue = tone_map(rgb, alpha, Output(srgb=True, background=(0.0, 0.0, 1.0)))
    np.testing.assert_allclose(blue[0, 1], srgb_encode(np.array([0.5, 0.5, 1.0])))
    half = np.full((1, 1, 3), 0.25, np.float32)
    rgba = tone_map(half, np.array([[0.5]], np.float32), Output(srgb=True, transparent=True))
    np.testing.assert_allclose(rgba[0, 0], [*srgb_encode(np.array([0.25] * 3)), 0.5])


def test_log_tone_is_monotonic_and_bounded() -> None:
    values = np.linspace(0, 50, 200, dtype=np.float32).reshape(1, -1, 1).repeat(3, axis=2)
    out = tone_map(values, np.ones(values.shape[:2], np.float32), Output(tone="log", log_k=9.0))[0, :, 0]
    assert np.all(np.diff(out) >= 0) and out[0] == 0.0 and out.max() == 1.0


def test_sixteen_bit_keeps_gradients_that_eight_bit_bands() -> None:
    ramp = np.linspace(0.5, 0.51, 256).reshape(1, -1, 1).repeat(3, axis=2)
    assert len(np.unique(quantize(ramp, 8))) <= 4
    assert len(np.unique(quantize(ramp, 16))) >= 200


def test_png16_round_trip_through_an_independent_decoder() -> None:
    rng = np.random.default_rng(1)
    for channels in (3, 4):
        pixels = rng.integers(0, 65536, size=(7, 5, channels), dtype=np.uint16)
        width, height, rows, info = pypng.Reader(bytes=encode_png(pixels)).read()
        assert (width, height, info["bitdepth"], info["planes"]) == (5, 7, 16, channels)
        np.testing.assert_array_equal(np.array(list(rows), dtype=np.uint16).reshape(7, 5, channels), pixels)


def test_png8_round_trip() -> None:
    pixels = np.arange(4 * 6 * 4, dtype=np.uint8).reshape(4, 6, 4)
    np.testing.assert_array_equal(decode_png(encode_png(pixels)), pixels)
