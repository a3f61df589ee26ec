"""Base-colour textures: Od(p) = base colour factor × texel(uv(p)) × vertex colour
(../shared/DESIGN.md §2). Decoding is here, and only here.

- Only PNG, JPEG and WebP are opened (Pillow ``formats=``), whatever the name says; a header
  claiming more than ``MAX_TEXTURE_PIXELS`` pixels is refused before any pixel is decoded.
- ``open_texture`` checks an image when the mesh is loaded (the header, then one decode: JPEG at
  its smallest draft scale, the others whole) and keeps its encoded bytes; a texture that cannot be
  read is a note naming the file and the reason, and its part keeps the factor colour.
- ``decoded_texels`` decodes for one render no larger than the output can show: the largest
  power-of-two reduction of the image whose longer side is still at least ``side`` texels (the
  plan's rule, app/plan/surfaces.py), JPEG by draft decoding (the IDCT scaled), then a box filter
  in linear light. Results are cached by (content hash, size). Texels stay sRGB-encoded bytes
  (RGBA, top row first): the GPU decodes them to linear before filtering (an SRGB8_ALPHA8
  texture), the oracle with ``colors.srgb_to_linear``.
- UVs follow glTF's convention everywhere: (0, 0) is the image's top-left corner; OBJ ``vt``
  (origin bottom-left) is flipped by its reader.
"""

from __future__ import annotations

import hashlib
import io
import warnings
from dataclasses import dataclass
from typing import Literal

import numpy as np
from PIL import Image, UnidentifiedImageError, WebPImagePlugin  # noqa: F401  (registers WEBP now, not lazily)

from app.common.lru import ByteLRU
from app.common.srgb import linear_to_srgb8, srgb_to_linear
from app.settings import MiB

Image.preinit()  # the PNG and JPEG readers imported now, not inside a parser guard (mesh/sandbox.py)
TEXTURE_FORMATS = ("PNG", "JPEG", "WEBP")
MAX_TEXTURE_PIXELS = 8192 * 8192  # a header claiming more is refused before decoding
MAX_TEXTURE_SIDE = 8192  # decoded textures are reduced to at most this many texels a side (GL's limits)
TEXEL_CACHE_BYTES = 256 * MiB
Wrap = Literal["repeat", "clamp", "mirror"]
NEAREST, LINEAR = 9728, 9729  # GL / glTF filter enums
LINEAR_MIPMAP_LINEAR = 9987
MIN_FILTERS = (NEAREST, LINEAR, 9984, 9985, 9986, LINEAR_MIPMAP_LINEAR)  # the *_MIPMAP_* between


@dataclass(frozen=True)
class Sampler:
    """How a texture is sampled (glTF sampler; OBJ: repeat unless ``-clamp on``)."""

    wrap_s: Wrap = "repeat"  # along u
    wrap_t: Wrap = "repeat"  # along v
    mag_filter: int = LINEAR  # NEAREST or LINEAR
    min_filter: int = LINEAR_MIPMAP_LINEAR  # one of MIN_FILTERS


@dataclass(frozen=True, eq=False)
class Texture:
    """An image checked at load time, kept encoded (decoded per render by ``decoded_texels``)."""

    name: str  # the file or glTF image it came from (for notes)
    data: bytes  # PNG, JPEG or WebP bytes
    width: int
    height: int
    digest: str  # sha256 of ``data``
    sampler: Sampler = Sampler()

    def with_sampler(self, sampler: Sampler) -> Texture:
        return Texture(self.name, self.data, self.width, self.height, self.digest, sampler)


def texture_note(name: str, reason: str) -> str:
    return f"the texture {name[:80]!r} is not used ({reason}); its part keeps the factor colour"


def _open(data: bytes) -> Image.Image:
    """The image's header, opened as PNG, JPEG or WebP only (raises OSError, ValueError or
    Image.DecompressionBombError/Warning)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", Image.DecompressionBombWarning)
        image = Image.open(io.BytesIO(data), formats=list(TEXTURE_FORMATS))
    width, height = image.size
    if width * height > MAX_TEXTURE_PIXELS:
        raise ValueError(f"its header claims {width}×{height} pixels, more than the limit of "
                         f"{MAX_TEXTURE_PIXELS}")
    return image


def open_texture(data: bytes, name: str, sampler: Sampler = Sampler()) -> Texture | str:
    """The texture in ``data``, checked (one decode), or a note saying why it cannot be used."""
    try:
        image = _open(data)
        width, height = image.size
        if image.format == "JPEG":
            image.draft("RGB", (max(1, width // 8), max(1, height // 8)))
        image.load()
    except (Image.DecompressionBombError, Image.DecompressionBombWarning):
        return texture_note(name, f"its header claims more pixels than the limit of {MAX_TEXTURE_PIXELS}")
    except UnidentifiedImageError:
        return texture_note(name, "it is not a PNG, JPEG or WebP image")
    except (OSError, ValueError, SyntaxError, EOFError) as exc:  # Pillow's errors for bad images
        detail = " ".join(str(exc).split())[:160] or type(exc).__name__
        return texture_note(name, detail)
    return Texture(name, data, width, height, hashlib.sha256(data).hexdigest(), sampler)


def reduction(texture: Texture, side: int) -> int:
    """The power-of-two reduction (1, 2, 4 ...) that keeps the longer side at least ``side``, and
    at most ``MAX_TEXTURE_SIDE``."""
    longest, factor = max(texture.width, texture.height), 1
    while longest // (2 * factor) >= max(side, 1) or -(-longest // factor) > MAX_TEXTURE_SIDE:
        factor *= 2
    return factor


_texels: ByteLRU[np.ndarray] = ByteLRU(TEXEL_CACHE_BYTES)


_TO_LINEAR = srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)  # sRGB byte -> linear


def _box_reduce(values: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(h, w, c) float32 averaged over boxes down to ``size`` (w, h): halved 2×2 at a time while
    the sides are even, the rest by Pillow's BOX filter per channel."""
    while _halves(size, values.shape):
        values = (values[0::2, 0::2] + values[1::2, 0::2] + values[0::2, 1::2] + values[1::2, 1::2]) * 0.25
    if values.shape[1::-1] == size:
        return values
    box = Image.Resampling.BOX
    channels = [np.asarray(Image.fromarray(np.ascontiguousarray(values[:, :, c]), mode="F").resize(size, box))
                for c in range(values.shape[2])]
    return np.stack(channels, axis=2)


def _halves(size: tuple[int, int], shape: tuple[int, ...]) -> bool:
    """Whether an (h, w) array halves 2×2 on the way to ``size`` (w, h)."""
    return shape[1] >= 2 * size[0] and shape[0] >= 2 * size[1] and not (shape[0] % 2 or shape[1] % 2)


def _linear_reduced(rgb: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """sRGB bytes (h, w, 3) as linear float32 averaged down to ``size``; the first 2×2 halving is
    made from the four quarters' bytes, so no full-size float array is made (half the time)."""
    if not _halves(size, rgb.shape):
        return _box_reduce(_TO_LINEAR[rgb], size)
    q = [_TO_LINEAR[rgb[i::2, j::2]] for i in (0, 1) for j in (0, 1)]
    return _box_reduce((q[0] + q[1] + q[2] + q[3]) * 0.25, size)


def _decode(texture: Texture, factor: int) -> np.ndarray:
    image = Image.open(io.BytesIO(texture.data), formats=list(TEXTURE_FORMATS))
    size = (max(1, -(-texture.width // factor)), max(1, -(-texture.height // factor)))
    if factor > 1 and image.format == "JPEG":
        image.draft("RGB", size)  # a scale of the IDCT at least ``size``
    rgba = np.asarray(image.convert("RGBA"), dtype=np.uint8)
    if rgba.shape[1::-1] == size:
        return np.ascontiguousarray(rgba)
    linear = _linear_reduced(rgba[:, :, :3], size)  # averaged in linear light
    alpha = _box_reduce(rgba[:, :, 3:].astype(np.float32), size)
    out = np.empty((size[1], size[0], 4), np.uint8)
    out[:, :, :3] = linear_to_srgb8(linear)
    out[:, :, 3] = np.rint(alpha[:, :, 0]).astype(np.uint8)
    return out


def decoded_texels(texture: Texture, side: int) -> np.ndarray:
    """(h, w, 4) uint8 sRGB-encoded RGBA texels, top row first, reduced by ``reduction(texture,
    side)`` (read-only, cached by content hash and size). Raises OSError/ValueError only where the
    image changed its mind since ``open_texture`` (it cannot: the bytes are the same)."""
    factor = reduction(texture, side)

    def make() -> np.ndarray:
        texels = _decode(texture, factor)
        texels.flags.writeable = False
        return texels

    return _texels.get_or_make((texture.digest, factor), make, lambda a: a.nbytes)
