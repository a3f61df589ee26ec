"""app/image/encode.py: every format round-trips through Pillow (PNG and lossless WebP exactly,
the lossy ones within the error docs/speed-accuracy.md states), quality and lossless take
effect, and formats that cannot hold the pixels are refused naming output.format."""

from __future__ import annotations

import numpy as np
import pytest

from app.common.errors import FacetError
from app.image.encode import MEDIA_TYPES, Encoding, available, decode_image, encode_image, image_suffix

LOSSY_MAX, LOSSY_RMSE = 48, 3.0  # 8-bit levels, as in tests/service/test_formats.py
MAGIC = {"png": b"\x89PNG", "webp": b"RIFF", "avif": b"ftypavif", "jpeg": b"\xff\xd8\xff"}


def shaded_ball(size: int = 64, alpha: bool = False) -> np.ndarray:
    """A smooth lit disc on black with a hard edge: what renders look like."""
    y, x = np.mgrid[0:size, 0:size] / (size - 1) * 2 - 1
    inside = x * x + y * y <= 0.8
    z = np.sqrt(np.clip(0.8 - x * x - y * y, 0, None))
    light = np.clip(0.2 + 0.8 * (-0.4 * x + 0.6 * -y + 0.7 * z), 0, 1)
    rgb = np.stack([light * 0.9, light * 0.6, light * 0.3], axis=-1) * inside[..., None]
    pixels = np.round(rgb * 255).astype(np.uint8)
    if alpha:
        pixels = np.concatenate([pixels, (inside * 255).astype(np.uint8)[..., None]], axis=-1)
    return pixels


def errors(a: np.ndarray, b: np.ndarray) -> tuple[int, float]:
    diff = a.astype(np.float64) - b.astype(np.float64)
    return int(np.abs(diff).max()), float(np.sqrt(np.mean(diff**2)))


@pytest.mark.parametrize("image_format", list(MEDIA_TYPES))
def test_each_format_round_trips(image_format):
    assert available(image_format), f"this Pillow cannot write {image_format}"
    pixels = shaded_ball()
    data = encode_image(pixels, Encoding(image_format))
    assert MAGIC[image_format] in data[:12]
    decoded = decode_image(data)
    assert decoded.shape == pixels.shape
    worst, rmse = errors(decoded, pixels)
    if image_format == "png":
        assert worst == 0
    else:
        assert 0 < worst <= LOSSY_MAX and rmse <= LOSSY_RMSE  # lossy, within the stated error


def test_lossless_webp_is_exact_with_alpha():
    pixels = shaded_ball(alpha=True)
    decoded = decode_image(encode_image(pixels, Encoding("webp", lossless=True)))
    assert decoded.shape == pixels.shape and np.array_equal(decoded, pixels)


@pytest.mark.parametrize("image_format", ["webp", "avif", "jpeg"])
def test_quality_trades_bytes_for_error(image_format):
    pixels = shaded_ball(128)
    low, high = (encode_image(pixels, Encoding(image_format, quality=q)) for q in (10, 95))
    assert len(low) < len(high)
    assert errors(decode_image(low), pixels)[1] > errors(decode_image(high), pixels)[1]


def test_formats_that_cannot_hold_the_pixels_are_refused():
    deep = shaded_ball().astype(np.uint16) * 257
    assert decode_image(encode_image(deep, Encoding("png")))[..., 0].shape == deep.shape[:2]  # PNG: 16 bits
    for image_format, pixels in (("webp", deep), ("jpeg", shaded_ball(alpha=True))):
        with pytest.raises(FacetError) as caught:
            encode_image(pixels, Encoding(image_format))
        assert caught.value.field == "output.format" and caught.value.status == 422


def test_media_types_and_suffixes():
    assert Encoding("avif").media_type == "image/avif"
    assert [image_suffix(f) for f in (None, "png", "webp", "avif", "jpeg")] == [
        ".png", ".png", ".webp", ".avif", ".jpg"]
