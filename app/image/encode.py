"""Image files in every output format: PNG (app/image/png.py, 8 or 16 bits), WebP (lossy, or
lossless), AVIF and JPEG (lossy, 8 bits) through Pillow; their media types and file extensions.

Lossy settings (what docs/speed-accuracy.md measures): chroma is kept at full resolution (4:4:4)
for AVIF and JPEG, since renders have sharp coloured edges that 4:2:0 smears over two pixels; AVIF
encodes at libavif speed 8 on one thread (a render worker owns one core; at 1024² speed 8 takes a
third of speed 6's time for 17% more bytes); lossless WebP at effort 50 (less than half the time of
100 for 4% more bytes); quality defaults to ``app.settings.LOSSY_QUALITY``. Measured by
``facet bench formats`` (docs/speed-accuracy.md).

Pillow is imported on first use (as in app/image/png.py): a PNG render, the common case and the
CLI's cold start, never loads it.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from app.common.errors import FacetError
from app.image.png import encode_png
from app.scene import Output
from app.settings import DEFAULT_COMPRESS_LEVEL, IMAGE_FORMATS, LOSSY_QUALITY

MEDIA_TYPES: Mapping[str, str] = {
    "png": "image/png",
    "webp": "image/webp",
    "avif": "image/avif",
    "jpeg": "image/jpeg",
}
FORMAT_OF_SUFFIX: Mapping[str, str] = {
    ".png": "png", ".webp": "webp", ".avif": "avif", ".jpg": "jpeg", ".jpeg": "jpeg"
}
SUFFIX_OF_FORMAT: Mapping[str, str] = {"png": ".png", "webp": ".webp", "avif": ".avif", "jpeg": ".jpg"}
LOSSLESS_EFFORT = 50  # lossless WebP's "quality": the effort spent on compression, 0-100
_PILLOW_FEATURE = {"webp": "webp", "avif": "avif", "jpeg": "jpg"}
_PILLOW_OPTIONS: Mapping[str, dict[str, object]] = {
    "webp": {"method": 4},
    "avif": {"subsampling": "4:4:4", "speed": 8, "max_threads": 1},
    "jpeg": {"subsampling": 0},
}


@dataclass(frozen=True)
class Encoding:
    """How to write an image: ``format`` one of IMAGE_FORMATS; ``quality`` 1-100 for the lossy
    ones (None: the format's default); ``lossless`` for WebP."""

    format: str = "png"
    quality: int | None = None
    lossless: bool = False
    compress_level: int = DEFAULT_COMPRESS_LEVEL  # PNG's zlib level

    @classmethod
    def of(cls, output: Output, compress_level: int = DEFAULT_COMPRESS_LEVEL) -> Encoding:
        """How a scene's output is written: its format (PNG when unset), quality, lossless flag."""
        return cls(output.format or "png", output.quality, output.lossless, compress_level)

    @property
    def media_type(self) -> str:
        return MEDIA_TYPES[self.format]


def available(image_format: str) -> bool:
    """Whether this Pillow can write ``image_format`` (PNG always: Facet writes it itself)."""
    if image_format == "png":
        return True
    from PIL import features  # only for the formats Pillow writes

    return bool(features.check(_PILLOW_FEATURE[image_format]))


def encoder_label(encoding: Encoding) -> str:
    """What decides the bytes of an encoding besides the pixels (part of the service's ETags):
    the format, its settings and, for Pillow's formats, Pillow's version."""
    if encoding.format == "png":
        return f"png-{encoding.compress_level}"
    from PIL import __version__ as pillow_version  # only for the formats Pillow writes

    options = sorted(_PILLOW_OPTIONS[encoding.format].items())
    return f"{encoding.format}-{encoding.quality}-{encoding.lossless}-{options}-pillow{pillow_version}"


def image_suffix(image_format: str | None) -> str:
    """The file extension written for an image format (``.png`` when unset)."""
    return SUFFIX_OF_FORMAT[image_format or "png"]


def encode_image(pixels: np.ndarray, encoding: Encoding) -> bytes:
    """``pixels``: (H, W, 3|4) uint8 (uint16 for PNG only), top row first -> the file's bytes.
    Raises a 422 FacetError naming ``output.format`` for a format this Pillow cannot write or
    pixels it cannot hold."""
    image_format = encoding.format
    if image_format not in IMAGE_FORMATS:
        raise FacetError(f"output.format: unknown image format {image_format!r}", 422, "output.format")
    if image_format == "png":
        return encode_png(pixels, encoding.compress_level)
    if pixels.dtype != np.uint8:
        raise FacetError(
            f"output.format: {image_format} holds 8 bits per channel; use png", 422, "output.format"
        )
    if not available(image_format):
        raise FacetError(
            f"output.format: this server's Pillow cannot write {image_format}; use png or webp",
            422,
            "output.format",
        )
    if image_format == "jpeg" and pixels.shape[2] == 4:
        raise FacetError("output.format: jpeg has no alpha channel", 422, "output.format")
    options = dict(_PILLOW_OPTIONS[image_format])
    if encoding.lossless and image_format == "webp":
        options.update(lossless=True, quality=LOSSLESS_EFFORT, exact=True)
    else:
        options["quality"] = encoding.quality or LOSSY_QUALITY[image_format]
    from PIL import Image  # only for the formats Pillow writes

    buffer = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(pixels)).save(buffer, format=image_format.upper(), **options)
    return buffer.getvalue()


def decode_image(data: bytes) -> np.ndarray:
    """Any 8-bit image file Pillow reads -> (H, W, 3|4) uint8, top row first."""
    from PIL import Image  # decoding is for tests and benchmarks

    with Image.open(io.BytesIO(data)) as image:
        return np.asarray(image.convert("RGBA" if "A" in image.getbands() else "RGB"))
