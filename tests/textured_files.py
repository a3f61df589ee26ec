"""Small textured files built by the tests themselves (CI has no asset folder): a unit quad facing
+Z with a texture, as GLB/glTF (image in a buffer view, a data URI or a file beside) and as OBJ +
MTL, and the textures: a 4×4 of distinct texels whose four corners differ (red top-left, green
top-right, blue bottom-left, yellow bottom-right), with sRGB 188 texels beside 0 and 255."""

from __future__ import annotations

import base64
import io
import json
import struct
from typing import Any

import numpy as np
from PIL import Image

RED, GREEN, BLUE, YELLOW = (255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0)
W, K, G = (255, 255, 255), (0, 0, 0), (188, 188, 188)  # white, black, sRGB 188 (linear 0.503)
CORNERS = np.array([
    [RED, W, K, GREEN],
    [K, G, W, G],
    [W, K, G, K],
    [BLUE, G, W, YELLOW],
], np.uint8)  # row 0 is the image's top
QUAD = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)  # counter-clockwise from +Z
QUAD_FACES = np.array([[0, 1, 2], [0, 2, 3]], np.uint16)
QUAD_UV = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)  # glTF: (0, 0) top-left, at (-1, 1)


def image_bytes(rgb: np.ndarray, fmt: str = "PNG") -> bytes:
    out = io.BytesIO()
    Image.fromarray(np.asarray(rgb, np.uint8)).save(out, fmt)
    return out.getvalue()


def quad_document(uv_sets: list[np.ndarray], image: dict[str, Any], sampler: dict[str, Any] | None,
                  texture_info: dict[str, Any], material: dict[str, Any] | None = None
                  ) -> tuple[dict[str, Any], bytes]:
    """A glTF document of the quad with ``uv_sets`` as TEXCOORD_0, 1 ... and its binary buffer."""
    blobs = [QUAD.tobytes(), QUAD_FACES.tobytes() + b"\0\0"]
    blobs += [np.asarray(u, np.float32).tobytes() for u in uv_sets]
    offsets = np.cumsum([0] + [len(b) for b in blobs])
    views = [{"buffer": 0, "byteOffset": int(o), "byteLength": len(b)}
             for o, b in zip(offsets, blobs, strict=False)]
    position = {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                "min": [-1, -1, 0], "max": [1, 1, 0]}
    accessors = [position, {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}]
    accessors += [{"bufferView": 2 + i, "componentType": 5126, "count": 4, "type": "VEC2"}
                  for i in range(len(uv_sets))]
    attributes = {"POSITION": 0} | {f"TEXCOORD_{i}": 2 + i for i in range(len(uv_sets))}
    binary = b"".join(blobs)
    image = dict(image)
    if "data" in image:  # the image's bytes: into the buffer as a view
        data = image.pop("data")
        views.append({"buffer": 0, "byteOffset": len(binary), "byteLength": len(data)})
        binary += data + b"\0" * (-len(data) % 4)
        image["bufferView"] = len(views) - 1
    texture: dict[str, Any] = {"source": 0}
    if sampler is not None:
        texture["sampler"] = 0
    document = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": attributes, "indices": 1, "material": 0}]}],
        "materials": [{"name": "quad", "pbrMetallicRoughness": {"baseColorTexture": texture_info,
                                                                "metallicFactor": 0.0}, **(material or {})}],
        "textures": [texture], "images": [image], "samplers": [sampler] if sampler is not None else [],
        "buffers": [{"byteLength": len(binary)}], "bufferViews": views, "accessors": accessors,
    }
    return document, binary


def glb(document: dict[str, Any], binary: bytes) -> bytes:
    text = json.dumps(document).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text
    chunks += struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def quad_glb(texture: bytes, *, uv: np.ndarray = QUAD_UV, sampler: dict[str, Any] | None = None,
             texture_info: dict[str, Any] | None = None, extra_uv: list[np.ndarray] = (),
             material: dict[str, Any] | None = None) -> bytes:
    """The quad as a GLB whose image is in a buffer view (``material``: more fields of its material)."""
    document, binary = quad_document([uv, *extra_uv], {"data": texture, "mimeType": "image/png"}, sampler,
                                     texture_info or {"index": 0}, material)
    return glb(document, binary)


def quad_gltf_with_uri(uri: str) -> dict[str, Any]:
    """The quad as a .gltf document (buffer as a data URI) whose image is ``uri``."""
    document, binary = quad_document([QUAD_UV], {"uri": uri}, None, {"index": 0})
    document["buffers"] = [{"byteLength": len(binary), "uri": data_uri(binary, "application/octet-stream")}]
    return document


def data_uri(blob: bytes, mime: str = "image/png") -> str:
    return f"data:{mime};base64," + base64.b64encode(blob).decode()


def quad_obj(map_line: str, mtl_name: str = "quad.mtl") -> tuple[bytes, bytes]:
    """(OBJ, MTL) of the quad; ``vt`` with OBJ's origin at the image's bottom-left."""
    obj = (f"mtllib {mtl_name}\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
           "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nusemtl tex\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    mtl = f"newmtl tex\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\n{map_line}\n"
    return obj.encode(), mtl.encode()
