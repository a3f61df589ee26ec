"""PNG encoding: a small exact zlib writer for 8-bit (Sub filter) and 16-bit RGB(A) (which
Pillow cannot write); Pillow decodes."""

from __future__ import annotations

import io
import struct
import zlib

import numpy as np

from app.settings import DEFAULT_COMPRESS_LEVEL


def encode_png(pixels: np.ndarray, compress_level: int = DEFAULT_COMPRESS_LEVEL) -> bytes:
    """``pixels``: (H, W, 3|4) uint8 or uint16, top row first."""
    if pixels.dtype == np.uint8:
        return _encode_png8(pixels, compress_level)
    if pixels.dtype == np.uint16:
        return _encode_png16(pixels, compress_level)
    raise TypeError(f"PNG pixels must be uint8 or uint16, not {pixels.dtype}")


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (
        struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    )


def _encode_png8(pixels: np.ndarray, compress_level: int) -> bytes:
    """8-bit RGB(A) with the Sub filter on every row, then zlib. Pillow tries all five filters
    on every row (its adaptive choice), which costs 3x the compression itself; Sub alone is what
    it picks for smooth renders anyway, and the files come out no larger."""
    height, width, channels = pixels.shape
    rows = np.ascontiguousarray(pixels).reshape(height, width * channels)
    raw = np.empty((height, 1 + width * channels), dtype=np.uint8)
    raw[:, 0] = 1  # filter type Sub: each byte minus the same channel of the pixel to its left
    raw[:, 1 : 1 + channels] = rows[:, :channels]
    np.subtract(rows[:, channels:], rows[:, :-channels], out=raw[:, 1 + channels :])  # wraps mod 256
    header = struct.pack(">IIBBBBB", width, height, 8, 6 if channels == 4 else 2, 0, 0, 0)
    return b"".join(
        [
            b"\x89PNG\r\n\x1a\n",
            _chunk(b"IHDR", header),
            _chunk(b"IDAT", zlib.compress(raw.data, compress_level)),
            _chunk(b"IEND", b""),
        ]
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
    from PIL import Image

    with Image.open(io.BytesIO(data)) as image:
        return np.asarray(image.convert("RGBA" if "A" in image.mode else "RGB"))
