"""PNG encoding: Pillow for 8-bit images, a small exact zlib writer for 16-bit RGB(A),
which Pillow cannot write."""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np
from PIL import Image

DEFAULT_COMPRESS_LEVEL = 1  # at large sizes encoding dominates; level 1 is 2-3x faster than 6


def encode_png(pixels: np.ndarray, compress_level: int = DEFAULT_COMPRESS_LEVEL) -> bytes:
    """``pixels``: (H, W, 3|4) uint8 or uint16, top row first."""
    if pixels.dtype == np.uint8:
        buffer = io.BytesIO()
        Image.fromarray(pixels, "RGBA" if pixels.shape[2] == 4 else "RGB").save(
            buffer, format="PNG", compress_level=compress_level
        )
        return buffer.getvalue()
    if pixels.dtype == np.uint16:
        return _encode_png16(pixels, compress_level)
    raise TypeError(f"PNG pixels must be uint8 or uint16, not {pixels.dtype}")


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


def _encode_png16(pixels: np.ndarray, compress_level: int) -> bytes:
    height, width, channels = pixels.shape
    colour_type = 6 if channels == 4 else 2
    big_endian = pixels.astype(">u2").reshape(height, width * channels)
    raw = np.zeros((height, 1 + width * channels * 2), dtype=np.uint8)  # filter byte 0 per row
    raw[:, 1:] = big_endian.view(np.uint8).reshape(height, -1)
    header = struct.pack(">IIBBBBB", width, height, 16, colour_type, 0, 0, 0)
    return b"".join(
        [
            b"\x89PNG\r\n\x1a\n",
            _chunk(b"IHDR", header),
            _chunk(b"IDAT", zlib.compress(raw.tobytes(), compress_level)),
            _chunk(b"IEND", b""),
        ]
    )


def decode_png(data: bytes) -> np.ndarray:
    """8-bit PNG bytes -> (H, W, C) uint8 array (tests decode 16-bit files with pypng)."""
    with Image.open(io.BytesIO(data)) as image:
        return np.asarray(image.convert("RGBA" if "A" in image.mode else "RGB"))
