"""A Mesh received from an untrusted process (app/mesh/isolate.py), rebuilt from checked parts.

The child that parsed a file may have been taken over, so nothing it sends is believed: every
array must have the Mesh's dtype and shape, be finite, and index only inside its arrays (a face
index past the vertices would become an out-of-bounds read in the GL driver); the Mesh is then
constructed anew (its read-only flags set, no cached value carried over).
"""

from __future__ import annotations

import functools
import hashlib
import io
import math
import pickle
from dataclasses import fields
from typing import Any

import numpy as np

from app.common.errors import MeshError
from app.mesh.materials import MeshMaterials, validate_materials
from app.mesh.model import Mesh, validate_arrays
from app.mesh.parsed import FileMaterial
from app.mesh.texture import MAX_TEXTURE_PIXELS, MIN_FILTERS, NEAREST, Sampler, Texture
from app.settings import MAX_TRIANGLES


@functools.cache
def numpy_globals() -> frozenset[tuple[str, str]]:
    """The (module, name) pairs numpy's own pickles of plain arrays and scalars name (they differ
    between numpy versions and pickle protocols, so they are recorded from a sample rather than
    written down)."""
    seen: set[tuple[str, str]] = set()

    class Recorder(pickle.Unpickler):
        def find_class(self, module: str, name: str) -> Any:
            seen.add((module, name))
            return super().find_class(module, name)

    sample: list[object] = [np.zeros((1, 3), dtype) for dtype in (np.float64, np.int64, np.int32, np.float32)]
    sample += [np.float64(1.0), np.int64(1), np.bool_(True), np.zeros((1, 3), np.float64)[:, :2]]
    for protocol in range(3, pickle.HIGHEST_PROTOCOL + 1):  # 2 would add _codecs.encode
        Recorder(io.BytesIO(pickle.dumps(sample, protocol=protocol))).load()
    return frozenset(seen)


def _array(value: object, dtype: type, shape: tuple[int | None, ...], what: str) -> np.ndarray:
    if not isinstance(value, np.ndarray) or value.dtype != np.dtype(dtype) or value.ndim != len(shape):
        raise MeshError(f"the parser's {what} is not a {np.dtype(dtype)} array of rank {len(shape)}")
    if any(want is not None and got != want for got, want in zip(value.shape, shape, strict=True)):
        raise MeshError(f"the parser's {what} has the shape {value.shape}")
    if value.dtype.kind == "f" and not np.isfinite(value).all():
        raise MeshError(f"the parser's {what} is not finite")
    return np.ascontiguousarray(value)


def _number(value: object) -> float | None:
    if value is None:
        return None
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    raise MeshError("a material of the parser is not a finite number")


def _color(value: object) -> tuple[float, float, float] | None:
    if value is None:
        return None
    if not isinstance(value, tuple) or len(value) != 3:
        raise MeshError("a material colour of the parser is not an RGB triple")
    red, green, blue = (_number(channel) for channel in value)
    if red is None or green is None or blue is None:
        raise MeshError("a material colour of the parser is not an RGB triple")
    return red, green, blue


def _optional_text(value: object) -> str | None:
    if value is not None and not isinstance(value, str):
        raise MeshError("a material name of the parser is not text")
    return value


def _part(value: object) -> FileMaterial:
    if type(value) is not FileMaterial or not isinstance(value.name, str):
        raise MeshError("a part of the parser is not a material")
    if any(flag is not None and not isinstance(flag, bool) for flag in (value.unlit, value.double_sided)):
        raise MeshError("a material flag of the parser is malformed")
    return FileMaterial(
        value.name, _color(value.diffuse_color), _color(value.specular_color),
        _number(value.ka), _number(value.kd), _number(value.ks), _number(value.m),
        _optional_text(value.texture), _number(value.alpha_cutoff), _number(value.opacity),
        value.unlit, _color(value.emission), value.double_sided,
    )


def _sampler(value: object) -> Sampler:
    if type(value) is not Sampler:
        raise MeshError("a texture sampler of the parser is malformed")
    wraps = ("repeat", "clamp", "mirror")
    if value.wrap_s not in wraps or value.wrap_t not in wraps or value.min_filter not in MIN_FILTERS \
            or value.mag_filter not in (NEAREST, NEAREST + 1):
        raise MeshError("a texture sampler of the parser is malformed")
    return Sampler(value.wrap_s, value.wrap_t, value.mag_filter, value.min_filter)


def _texture(value: object) -> Texture | None:
    """The texture rebuilt with its digest recomputed here (its texels are decoded where it is
    drawn, by app/mesh/texture.py's bounded decoder, which checks the header again)."""
    if value is None:
        return None
    if type(value) is not Texture or not isinstance(value.data, bytes) or not isinstance(value.name, str):
        raise MeshError("a texture of the parser is malformed")
    width, height = value.width, value.height
    if not all(type(side) is int and side > 0 for side in (width, height)) \
            or width * height > MAX_TEXTURE_PIXELS:
        raise MeshError("a texture of the parser has a malformed size")
    digest = hashlib.sha256(value.data).hexdigest()
    return Texture(value.name, value.data, width, height, digest, _sampler(value.sampler))


def _materials(value: object, faces: int) -> MeshMaterials | None:
    if value is None:
        return None
    if type(value) is not MeshMaterials or not isinstance(value.parts, tuple) or not value.parts:
        raise MeshError("the parser's materials are not a list of parts")
    parts = tuple(_part(part) for part in value.parts)
    face_parts = _array(value.face_parts, np.int32, (faces,), "face parts")
    colors, uvs = value.corner_colors, value.corner_uvs
    corner = None if colors is None else _array(colors, np.float32, (faces, 3, 3), "corner colours")
    corner_uvs = None if uvs is None else _array(uvs, np.float32, (faces, 3, 2), "texture coordinates")
    if not isinstance(value.textures, tuple):
        raise MeshError("the parser's textures are not a list")
    textures = tuple(_texture(texture) for texture in value.textures)
    return validate_materials(parts, face_parts, corner, faces, corner_uvs, textures)


def _text(value: object, what: str) -> str:
    if not isinstance(value, str):
        raise MeshError(f"the parser's {what} is not text")
    return value


def checked_mesh(value: object, max_triangles: int = MAX_TRIANGLES) -> Mesh:
    """A new Mesh from ``value`` if it is one in every respect; MeshError otherwise."""
    if type(value) is not Mesh:
        raise MeshError("the parser returned no mesh")
    state = {f.name: getattr(value, f.name, None) for f in fields(Mesh)}
    vertices = _array(state["vertices"], np.float64, (None, 3), "vertices")
    faces = _array(state["faces"], np.int64, (None, 3), "faces")
    validate_arrays(vertices, faces, max_triangles)
    normals = state["normals"]
    radius, closed, notes = state["radius"], state["closed"], state["notes"]
    if not isinstance(radius, float) or not math.isfinite(radius) or radius <= 0:
        raise MeshError("the parser's radius is not a positive number")
    if not isinstance(closed, bool) or not isinstance(notes, tuple):
        raise MeshError("the parser's mesh flags are malformed")
    return Mesh(
        name=_text(state["name"], "name"),
        vertices=vertices,
        faces=faces,
        normals=None if normals is None else _array(normals, np.float64, (len(vertices), 3), "normals"),
        center=_array(state["center"], np.float64, (3,), "centre"),
        radius=radius,
        content_hash=_text(state["content_hash"], "hash"),
        closed=closed,
        materials=_materials(state["materials"], len(faces)),
        notes=tuple(_text(note, "note") for note in notes),
    )
