"""glTF 2.0 materials as the model's (../shared/DESIGN.md §2), per primitive.

The rule (``pbr_material``), for a material's ``pbrMetallicRoughness`` (glTF defaults where a
factor is absent: base colour 1, metallic 1, roughness 1); factors are linear, clipped to [0, 1]:

- Od = baseColorFactor (RGB), times COLOR_0 per corner (``corner_colors``; linear, alpha ignored;
  unsigned byte/short colours normalised). ka and kd are the scene's: glTF has no ambient or
  diffuse weight, and metallic does not darken the diffuse term (a Phong scene has no environment
  for a metal to reflect).
- Specular colour: the reflectance at normal incidence F0 = 0.04·(1 − metallic) + baseColor·metallic
  (per channel): Os = F0 / max(F0), and ks = max(F0)·(1 − α) with α = roughness², so Ks·Os is F0 for
  a mirror-smooth surface and fades to 0 for a fully rough one. The fade stands in for the energy a
  rough lobe spreads out: the model's specular term has no N·L factor, so a broad lobe at full
  strength would add one flat wash of colour to every lit point (glTF's defaults, metallic 1 and
  roughness 1, would draw a white metal as a flat white).
- Exponent: the Blinn–Phong exponent of the roughness, m = 2/α² − 2, clipped to [0, 1e9]
  (roughness 0 gives 1e9, roughness 1 gives 0). It is a Blinn (N·H) exponent; under
  ``specular_model: "phong"`` (R·V) the same m draws a narrower highlight.
- Od's texture: ``baseColorTexture`` multiplies Od per pixel (app/mesh/gltf_textures.py).
- ``alphaMode`` MASK: a textured part is not drawn where baseColorFactor's alpha × the texel's
  alpha is below ``alphaCutoff`` (default 0.5); an untextured MASK part and BLEND are drawn opaque
  (noted).
- ``KHR_materials_unlit``: the part is Od alone (factor × texel × COLOR_0), unlit.
- ``emissiveFactor``: an emission E added to I after the model's sum, unlit (DESIGN.md §2); the
  ``emissiveTexture`` is not sampled (noted), so E is the factor alone.
- ``doubleSided`` (default false): where every part of the mesh is single-sided, back faces are
  not drawn (culled, as glTF viewers do); where the parts differ, every face is drawn double-sided
  (noted; ``mixed_sides_note``), as Facet draws every other format.
- Not read: the other textures (noted), COLOR_0's alpha, the other material extensions (noted).

A primitive without a material takes the scene's (a part "scene"), or, with COLOR_0, white times its
colours (a part "colors"). A file without materials and colours has none (None).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.mesh.colors import COLORS_PART, SCENE_PART, split_color
from app.mesh.parsed import FileMaterial
from app.settings import MAX_EXPONENT

_DTYPES = {5121: ("<u1", 255.0), 5123: ("<u2", 65535.0), 5126: ("<f4", 1.0)}
DIELECTRIC_F0 = 0.04
UNLIT = "KHR_materials_unlit"


def _list(document: dict[str, Any], key: str) -> list[Any]:
    value = document.get(key)
    return value if isinstance(value, list) else []


def _unit(value: Any, default: float) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return min(max(float(value), 0.0), 1.0) if ok else default


def pbr_material(name: str, material: Any, notes: list[str]) -> FileMaterial:
    """A glTF material as the model's fields, by the rule in the module docstring."""
    pbr = material.get("pbrMetallicRoughness") if isinstance(material, dict) else None
    pbr = pbr if isinstance(pbr, dict) else {}
    factor = pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])
    if not (isinstance(factor, list) and len(factor) == 4):
        notes.append(f"the baseColorFactor of glTF material {name[:60]!r} is not 4 numbers; white is used")
        factor = [1.0, 1.0, 1.0, 1.0]
    base = np.array([_unit(c, 1.0) for c in factor[:3]])
    metallic, roughness = _unit(pbr.get("metallicFactor"), 1.0), _unit(pbr.get("roughnessFactor"), 1.0)
    f0, os_ = split_color(DIELECTRIC_F0 * (1.0 - metallic) + base * metallic)
    alpha = roughness * roughness
    ks = f0 * (1.0 - alpha)
    tiny = alpha * alpha * MAX_EXPONENT <= 2.0  # 2/α² − 2 at or past the limit (α = 0 included)
    m = MAX_EXPONENT if tiny else min(2.0 / (alpha * alpha) - 2.0, MAX_EXPONENT)
    od = (float(base[0]), float(base[1]), float(base[2]))
    mode = material.get("alphaMode", "OPAQUE") if isinstance(material, dict) else "OPAQUE"
    cutoff = _unit(material.get("alphaCutoff"), 0.5) if mode == "MASK" else None
    if mode == "BLEND":
        notes.append(f"glTF material {name[:60]!r} has alphaMode BLEND, drawn opaque (no transparency)")
    extensions = material.get("extensions") if isinstance(material, dict) else None
    unlit = True if isinstance(extensions, dict) and UNLIT in extensions else None
    emissive = material.get("emissiveFactor") if isinstance(material, dict) else None
    emission = None
    if isinstance(emissive, list) and len(emissive) == 3 and any(_unit(c, 0.0) > 0.0 for c in emissive):
        emission = (_unit(emissive[0], 0.0), _unit(emissive[1], 0.0), _unit(emissive[2], 0.0))
    opacity = None if cutoff is None else _unit(factor[3], 1.0)
    double_sided = isinstance(material, dict) and material.get("doubleSided") is True  # default: false
    return FileMaterial(name, diffuse_color=od, specular_color=os_, ks=ks, m=max(m, 0.0), alpha_cutoff=cutoff,
                        opacity=opacity, unlit=unlit, emission=emission, double_sided=double_sided)


def mixed_sides_note(parts: tuple[FileMaterial, ...]) -> list[str]:
    """A note where some parts are single-sided (doubleSided false) and others are not: then every
    face is drawn double-sided (back faces are culled only where every part says so)."""
    single = [part.name for part in parts if part.double_sided is False]
    if not single or len(single) == len(parts):
        return []
    return [f"{len(single)} of {len(parts)} parts are single-sided (glTF doubleSided false, e.g. "
            f"{single[0][:60]!r}) and the others are not: every face is drawn double-sided"]


def texture_notes(document: dict[str, Any]) -> list[str]:
    """Notes for what the file has that is not drawn: textures other than the base colour's,
    material extensions."""
    notes = []
    materials = [m for m in _list(document, "materials") if isinstance(m, dict)]
    unread: set[str] = set()
    for material in materials:
        pbr = material.get("pbrMetallicRoughness")
        keys = list(material) + (list(pbr) if isinstance(pbr, dict) else [])
        unread |= {str(k) for k in keys if str(k).endswith("Texture") and k != "baseColorTexture"}
    if unread:
        shown = ", ".join(sorted(unread))[:120]
        notes.append(f"glTF {shown} textures are not sampled (only baseColorTexture)")
    extensions = sorted({str(k) for m in materials if isinstance(m.get("extensions"), dict)
                         for k in m["extensions"]} - {UNLIT})
    if extensions:
        notes.append(f"glTF material extensions are not read ({', '.join(extensions)[:120]})")
    return notes


def read_vectors(document: dict[str, Any], buffers: list[bytes], index: int, kinds: tuple[str, ...],
                 width: int) -> np.ndarray | None:
    """An accessor of one of ``kinds`` as (count, width) float64 (its first ``width`` components;
    unsigned byte/short normalised, non-finite values 0), or None if it is not one this reads
    (another type or component, sparse, not within its buffer: app/mesh/gltf_check.py checked
    the rest)."""
    accessor = document["accessors"][index]
    component, kind = accessor.get("componentType"), accessor.get("type")
    if component not in _DTYPES or kind not in kinds or "sparse" in accessor:
        return None
    stored, (code, scale), count = int(str(kind)[-1]), _DTYPES[component], int(accessor["count"])
    if "bufferView" not in accessor:
        return np.zeros((count, width))
    dtype = np.dtype(code)
    view = document["bufferViews"][accessor["bufferView"]]
    start = int(view.get("byteOffset", 0)) + int(accessor.get("byteOffset", 0))
    item = dtype.itemsize * stored
    stride = int(view.get("byteStride") or item)
    raw = np.frombuffer(buffers[view["buffer"]], np.uint8)
    if count == 0 or start + (count - 1) * stride + item > len(raw):
        return None  # never read past the buffer (a data URI shorter than its estimate)
    rows = np.lib.stride_tricks.as_strided(raw[start:], shape=(count, item), strides=(stride, 1))
    values = np.ascontiguousarray(rows).view(dtype).reshape(count, stored)[:, :width].astype(np.float64)
    values /= scale
    values[~np.isfinite(values)] = 0.0
    return values


def read_colors(document: dict[str, Any], buffers: list[bytes], index: int) -> np.ndarray | None:
    """A COLOR_0 accessor as (count, 3) linear RGB in [0, 1] (alpha dropped), or None if it is not
    a colour accessor this reads (VEC3/VEC4 of float, unsigned byte or short)."""
    values = read_vectors(document, buffers, index, ("VEC3", "VEC4"), 3)
    return None if values is None else np.clip(values, 0.0, 1.0)


def primitive_part(document: dict[str, Any], primitive: dict[str, Any], has_colors: bool,
                   notes: list[str]) -> tuple[object, FileMaterial]:
    """(a key shared by primitives of one part, the part's material) of a primitive."""
    materials = _list(document, "materials")
    index = primitive.get("material")
    if index is not None:
        if isinstance(index, int) and not isinstance(index, bool) and 0 <= index < len(materials):
            material = materials[index]
            name = material.get("name") if isinstance(material, dict) else None
            return index, pbr_material(str(name) if name else f"material {index}", material, notes)
        notes.append(f"a glTF primitive refers to material {str(index)[:20]}, which does not exist; it "
                     "takes the scene's material")
    return ("colors", COLORS_PART) if has_colors else ("scene", SCENE_PART)
