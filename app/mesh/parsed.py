"""What a format reader returns: triangles in the file's own units, before validation and
normalisation (app/mesh/model.py), with the materials the file itself carries.

Materials (``../shared/DESIGN.md`` §3, "Materials from the file"): a mesh may consist of parts,
each with a ``FileMaterial`` that gives only what the file says (an OBJ+MTL gives Ka, Kd, Ks, Ns;
a 3MF or PLY only a colour); the plan fills what a part leaves out from the scene's ``Material``.
Colours are linear RGB in [0, 1]: readers convert 8-bit sRGB colours (PLY, OFF, 3MF, STL) to
linear, and take float factors (glTF baseColorFactor and COLOR_0, MTL Ka/Kd/Ks) as they are.
``corner_colors`` multiply the part's diffuse colour Od per triangle corner (glTF COLOR_0 times
baseColorFactor; per-vertex and per-face colours alike). ``corner_uvs`` are texture coordinates per
triangle corner in glTF's convention ((0, 0) the image's top-left); ``textures`` one base-colour
texture (app/mesh/texture.py) or None per part: the texel multiplies the part's Od too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from app.mesh.texture import Texture

Color = tuple[float, float, float]


@dataclass(frozen=True)
class FileMaterial:
    """One part's material as the file gives it; None: not given (the scene's value is used)."""

    name: str
    diffuse_color: Color | None = None  # Od
    specular_color: Color | None = None  # Os
    ka: float | None = None
    kd: float | None = None
    ks: float | None = None
    m: float | None = None
    texture: str | None = None  # the name of the part's base-colour texture (the texels: ParsedMesh)
    alpha_cutoff: float | None = None  # glTF alphaMode MASK: not drawn where opacity × texel alpha < it
    opacity: float | None = None  # glTF baseColorFactor's alpha (with alpha_cutoff)
    unlit: bool | None = None  # KHR_materials_unlit: I = Od alone (no light, no ambient weight)
    emission: Color | None = None  # glTF emissiveFactor (linear): added to I, unlit
    double_sided: bool | None = None  # glTF doubleSided (False: its back faces are not drawn)


@dataclass
class ParsedMesh:
    """Triangles as read, in the file's units (not yet validated)."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64
    normals: np.ndarray | None = None  # (V, 3) per-vertex normals stored in the file
    parts: tuple[FileMaterial, ...] = ()  # empty: the file has no materials
    face_parts: np.ndarray | None = None  # (F,) int32 index into parts (None: all part 0)
    corner_colors: np.ndarray | None = None  # (F, 3, 3) float32 linear multipliers of Od
    corner_uvs: np.ndarray | None = None  # (F, 3, 2) float32 texture coordinates (glTF convention)
    textures: tuple[Texture | None, ...] = ()  # per part (empty: none textured)
    notes: list[str] = field(default_factory=list)  # e.g. "textures are not sampled"
