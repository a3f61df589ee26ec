"""glTF base-colour textures: ``pbrMetallicRoughness.baseColorTexture`` as the part's texture of Od
(../shared/DESIGN.md §2), read by the specification's rules, not trimesh's.

- The image: from a buffer view, a ``data:`` URI (base64), or a file beside the mesh (``siblings``,
  under the sibling rules: a plain relative name, app/mesh/references.py); ``EXT_texture_webp``'s
  source is preferred where given. The bytes are opened by app/mesh/texture.py (PNG, JPEG, WebP
  only, whatever the MIME type says; KTX2/Basis fall back to the factor colour with a note).
- The coordinates: ``TEXCOORD_<texCoord>`` (0 or 1, or any set the primitive has), float or
  normalised unsigned byte/short, with ``KHR_texture_transform`` (offset, rotation, scale and its
  own ``texCoord``) applied to them on reading: uv' = T·R·S·uv, exact, since the transform is
  affine and coordinates are interpolated linearly.
- The sampler: wrapS/wrapT (REPEAT, CLAMP_TO_EDGE, MIRRORED_REPEAT; default REPEAT), magFilter
  and minFilter (default LINEAR and LINEAR_MIPMAP_LINEAR, the usual choice where the file says none).
A texture that cannot be used leaves the factor colour, with a note naming it and why.
"""

from __future__ import annotations

import base64
import binascii
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from app.mesh import references
from app.mesh.gltf_materials import read_vectors
from app.mesh.texture import (
    LINEAR,
    LINEAR_MIPMAP_LINEAR,
    MIN_FILTERS,
    NEAREST,
    Sampler,
    Texture,
    Wrap,
    open_texture,
    texture_note,
)

WRAPS: dict[int, Wrap] = {10497: "repeat", 33071: "clamp", 33648: "mirror"}
TextureUse = tuple[Texture | None, int, np.ndarray | None]  # (texture, texCoord set, uv transform)


def _entry(document: dict[str, Any], key: str, index: Any) -> dict[str, Any] | None:
    items = document.get(key)
    if not isinstance(items, list) or not isinstance(index, int) or isinstance(index, bool):
        return None
    entry = items[index] if 0 <= index < len(items) else None
    return entry if isinstance(entry, dict) else None


def _number(value: Any, default: float) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return float(value) if ok else default


def sampler_of(document: dict[str, Any], texture: dict[str, Any]) -> Sampler:
    """The texture's sampler by the spec's enums (what is absent or unknown: the defaults)."""
    sampler = _entry(document, "samplers", texture.get("sampler")) or {}
    mag, minify = sampler.get("magFilter"), sampler.get("minFilter")
    return Sampler(
        wrap_s=WRAPS.get(sampler.get("wrapS", 10497), "repeat"),
        wrap_t=WRAPS.get(sampler.get("wrapT", 10497), "repeat"),
        mag_filter=mag if mag in (NEAREST, LINEAR) else LINEAR,
        min_filter=minify if minify in MIN_FILTERS else LINEAR_MIPMAP_LINEAR,
    )


def uv_transform(info: dict[str, Any]) -> tuple[int, np.ndarray | None]:
    """(texCoord set, the 3×3 KHR_texture_transform matrix T·R·S or None) of a textureInfo."""
    texcoord = info.get("texCoord", 0)
    extensions = info.get("extensions")
    transform = extensions.get("KHR_texture_transform") if isinstance(extensions, dict) else None
    if not isinstance(transform, dict):
        return texcoord, None
    offset, scale = transform.get("offset", [0.0, 0.0]), transform.get("scale", [1.0, 1.0])
    offset = offset if isinstance(offset, list) and len(offset) == 2 else [0.0, 0.0]
    scale = scale if isinstance(scale, list) and len(scale) == 2 else [1.0, 1.0]
    r = _number(transform.get("rotation"), 0.0)
    t = np.array([[1, 0, _number(offset[0], 0.0)], [0, 1, _number(offset[1], 0.0)], [0, 0, 1]])
    rotation = np.array([[math.cos(r), math.sin(r), 0], [-math.sin(r), math.cos(r), 0], [0, 0, 1]])
    s = np.diag([_number(scale[0], 1.0), _number(scale[1], 1.0), 1.0])
    return transform.get("texCoord", texcoord), t @ rotation @ s


def transformed(uv: np.ndarray, matrix: np.ndarray | None) -> np.ndarray:
    """(n, 2) coordinates through a KHR_texture_transform matrix."""
    return uv if matrix is None else uv @ matrix[:2, :2].T + matrix[:2, 2]


class TextureReader:
    """The base-colour textures of one document, each read once (by texture index)."""

    def __init__(self, document: dict[str, Any], buffers: list[bytes], siblings: Mapping[str, bytes] | None,
                 notes: list[str]):
        self.document, self.buffers, self.siblings, self.notes = document, buffers, siblings, notes
        self._read: dict[int, Texture | None] = {}

    def base_color(self, material: Any) -> TextureUse:
        """The material's base-colour texture with its coordinate set and transform."""
        pbr = material.get("pbrMetallicRoughness") if isinstance(material, dict) else None
        info = pbr.get("baseColorTexture") if isinstance(pbr, dict) else None
        if not isinstance(info, dict):
            return None, 0, None
        texcoord, matrix = uv_transform(info)
        index = info.get("index")
        if isinstance(index, int) and not isinstance(index, bool) and index not in self._read:
            self._read[index] = self._texture(index)
        return self._read.get(index) if isinstance(index, int) else None, texcoord, matrix

    def _texture(self, index: int) -> Texture | None:
        texture = _entry(self.document, "textures", index)
        if texture is None:
            self.notes.append(f"a glTF material refers to texture {index}, which does not exist")
            return None
        extensions = texture.get("extensions")
        extensions = extensions if isinstance(extensions, dict) else {}
        webp = extensions.get("EXT_texture_webp")
        source = webp.get("source") if isinstance(webp, dict) else texture.get("source")
        label = f"glTF image {source}"
        image = _entry(self.document, "images", source)
        if image is None:
            unsupported = ", ".join(sorted(str(k) for k in extensions))[:80] or "no source image"
            self.notes.append(texture_note(f"glTF texture {index}", f"it has {unsupported}"))
            return None
        data, reason = self._image_bytes(image)
        uri = image.get("uri")
        file_name = uri if isinstance(uri, str) and not references.is_data_uri(uri) else None
        label = str(image.get("name") or file_name or label)[:80]
        if data is None:
            self.notes.append(texture_note(label, reason))
            return None
        opened = open_texture(data, label, sampler_of(self.document, texture))
        if isinstance(opened, str):
            self.notes.append(opened)
            return None
        return opened

    def _image_bytes(self, image: dict[str, Any]) -> tuple[bytes | None, str]:
        view = _entry(self.document, "bufferViews", image.get("bufferView"))
        if view is not None:
            blob = self.buffers[view["buffer"]]
            start = int(view.get("byteOffset", 0))
            return blob[start : start + int(view["byteLength"])], ""
        uri = image.get("uri")
        if not isinstance(uri, str):
            return None, "it has neither a buffer view nor a uri"
        if references.is_data_uri(uri):
            try:
                return base64.b64decode(uri[uri.index("base64,") + 7 :], validate=False), ""
            except (ValueError, binascii.Error):
                return None, "its data URI is not base64"
        reason = references.uri_problem(uri)
        if reason is not None:
            return None, reason
        if self.siblings is None:
            return None, "the mesh was given alone (self-contained)"
        blob = references.lookup(self.siblings, uri, uri=True)
        return (blob, "") if blob is not None else (None, "it was not given beside the mesh")

    def uvs(self, primitive: dict[str, Any], texcoord: Any, matrix: np.ndarray | None) -> np.ndarray | None:
        """The primitive's (V, 2) coordinates of set ``texcoord`` (transformed), or None."""
        attributes = primitive.get("attributes", {})
        source = attributes.get(f"TEXCOORD_{texcoord}") if isinstance(texcoord, int) else None
        if not isinstance(source, int) or _entry(self.document, "accessors", source) is None:
            return None
        values = read_vectors(self.document, self.buffers, source, ("VEC2",), 2)
        return None if values is None else transformed(values, matrix)


def image_uris(document: Mapping[str, Any]) -> list[str]:
    """The glTF images that name a file beside the mesh (data URIs and buffer views excluded)."""
    images = document.get("images")
    out = []
    for image in images if isinstance(images, list) else []:
        uri = image.get("uri") if isinstance(image, dict) else None
        if isinstance(uri, str) and not references.is_data_uri(uri) and "bufferView" not in image:
            out.append(uri)
    return out
