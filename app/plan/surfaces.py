"""The materials of one render resolved to the model's effective colours, per part of the mesh:
ambient term Ia·Ka·Od, diffuse Cd = Kd·Od, specular Cs = Ks·Os and the exponent m
(``../shared/DESIGN.md`` §3, "Materials from the file").

A part's material is, field by field: the scene's per-part override (``scene.parts[name]``), else
the file's value (with ``material.source: "file"``), else the scene's ``Material``. Per-corner
colours of the file (glTF COLOR_0, PLY/OFF/STL/3MF colours) multiply Od (so the ambient and
diffuse terms) corner by corner. Every mesh has a table (one shape for every consumer): a mesh
without materials, or whose parts all resolve to one material without corner colours or textures,
has a one-row table (``SurfaceTable.uniform``), which the GPU draws with uniforms and pays nothing.

Textures (``PartTexture``): a part's base-colour texture multiplies its Od (so Ca and Cd, never Cs),
decoded for this render no larger than the output can show. The rule (``texture_side``): the part
could fill the output, so it needs at most (the output's longer side) / (the UV extent of the part,
in texture widths, at least 1/16) texels along the texture's longer side; the image is decoded at
the largest power-of-two reduction that still has that many (app/mesh/texture.py), and the GPU
mipmaps it from there.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from app.common.lru import ByteLRU
from app.mesh import FileMaterial, Mesh
from app.mesh.colors import srgb_to_linear
from app.mesh.texture import Sampler, decoded_texels, reduction
from app.scene import Material, Output, PartMaterial, Scene

FIELDS = ("ka", "kd", "ks", "m", "diffuse_color", "specular_color")
MIN_UV_EXTENT = 1.0 / 16.0  # a part using less of its texture is decoded as if it used this much
_brightest: ByteLRU[tuple[float, float, float]] = ByteLRU(1 << 20, max_entries=4096)  # by texels' key


@dataclass(frozen=True, eq=False)
class PartTexture:
    """One part's texture as this render samples it."""

    texels: np.ndarray  # (h, w, 4) uint8 sRGB-encoded RGBA, top row first (v = 0)
    key: tuple[str, int]  # (content hash, reduction): equal keys are equal texels
    sampler: Sampler
    alpha_cutoff: float | None = None  # alphaMode MASK: not drawn where opacity × texel alpha < this
    opacity: float = 1.0
    brightest: tuple[float, float, float] = (1.0, 1.0, 1.0)  # the largest texel per channel, linear


@dataclass(frozen=True)
class SurfaceTable:
    """One row per part: what the shaders' material buffer holds (float64 here)."""

    names: tuple[str, ...]
    ambient: np.ndarray  # (P, 3) Ia * Ka * Od
    diffuse: np.ndarray  # (P, 3) Kd * Od
    specular: np.ndarray  # (P, 3) Ks * Os
    m: np.ndarray  # (P,)
    face_parts: np.ndarray  # (F,) int32: the row of each triangle
    corner_colors: np.ndarray | None  # (F, 3, 3) float32 multipliers of Od, None: all 1
    emission: np.ndarray | None = None  # (P, 3) emission added unlit (glTF emissiveFactor), None: 0
    textures: tuple[PartTexture | None, ...] = ()  # per row (empty: no part is textured)
    corner_uvs: np.ndarray | None = None  # (F, 3, 2) texture coordinates, with ``textures``
    cull_back: bool = False  # every part single-sided (glTF doubleSided false): back faces not drawn

    @property
    def textured(self) -> bool:
        return bool(self.textures)

    @property
    def alpha_mask(self) -> bool:
        return any(t is not None and t.alpha_cutoff is not None for t in self.textures)

    @property
    def uniform(self) -> bool:
        """One material over the whole mesh (one row, no corner colours, textures or emission)."""
        plain = self.corner_colors is None and self.emission is None and not self.textured
        return len(self.names) == 1 and plain

    @property
    def uses_specular(self) -> bool:
        return bool((self.specular.max(axis=1) > 0.0).any())

    def rows(self) -> np.ndarray:
        """(P, 16) float32 rows for the GPU: ambient, diffuse, specular, m, emission (colours
        padded to 4)."""
        out = np.zeros((len(self.names), 16), dtype=np.float64)
        out[:, 0:3], out[:, 4:7], out[:, 8:11], out[:, 11] = self.ambient, self.diffuse, self.specular, self.m
        out[:, 12:15] = self.emissions()
        return out.astype(np.float32)

    def emissions(self) -> np.ndarray:
        """(P, 3) the emission of each row (0 without)."""
        return np.zeros((len(self.names), 3)) if self.emission is None else self.emission

    def brightest_tints(self) -> np.ndarray:
        """(P, 3) per part, the largest corner colour per channel (1 without corner colours)."""
        tints = np.ones((len(self.names), 3))
        if self.corner_colors is not None:
            tints[:] = 0.0
            np.maximum.at(tints, self.face_parts, self.corner_colors.max(axis=1).astype(np.float64))
        return tints

    def brightest_texels(self) -> np.ndarray:
        """(P, 3) per part, its texture's largest texel per channel, linear (1 without a texture)."""
        texels = np.ones((len(self.names), 3))
        for row, texture in enumerate(self.textures):
            if texture is not None:
                texels[row] = texture.brightest
        return texels

    def corner_surfaces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per triangle corner (F, 3, ...): ambient, diffuse, specular colours and m (for the oracle)."""
        parts = self.face_parts
        tint = np.ones((len(parts), 3, 3))
        if self.corner_colors is not None:
            tint = self.corner_colors.astype(np.float64)
        ambient = self.ambient[parts][:, None, :] * tint
        diffuse = self.diffuse[parts][:, None, :] * tint
        specular = np.repeat(self.specular[parts][:, None, :], 3, axis=1)
        return ambient, diffuse, specular, np.repeat(self.m[parts][:, None], 3, axis=1)

    def corner_emissions(self) -> np.ndarray:
        """(F, 3, 3) the emission at every triangle corner (for the oracle)."""
        return np.repeat(self.emissions()[self.face_parts][:, None, :], 3, axis=1)


def part_material(scene: Scene, part: FileMaterial | None, override: PartMaterial | None) -> Material:
    """The effective material of one part (field by field: override, file, scene)."""
    base = scene.material
    values = {}
    for name in FIELDS:
        value = getattr(override, name) if override is not None else None
        if value is None and part is not None and scene.material.source == "file":
            value = getattr(part, name)
        values[name] = getattr(base, name) if value is None else value
    return base.model_copy(update=values)


def one_row(name: str, material: Material, ambient: object, faces: int) -> SurfaceTable:
    """The table of a mesh under one material (``ambient``: Ia)."""
    return _table((name,), [material], np.asarray(ambient, dtype=np.float64),
                  np.broadcast_to(np.int32(0), (faces,)))


def _table(names: tuple[str, ...], materials: list[Material], ia: np.ndarray, face_parts: np.ndarray,
           corner_colors: np.ndarray | None = None, textures: tuple[PartTexture | None, ...] = (),
           corner_uvs: np.ndarray | None = None, unlit: np.ndarray | None = None,
           emission: np.ndarray | None = None) -> SurfaceTable:
    """The rows of ``materials``; ``unlit`` (P,) rows are Od alone (KHR_materials_unlit): the
    ambient colour Od, no diffuse, no specular."""
    od = np.array([m.diffuse_color for m in materials], dtype=np.float64)
    os_ = np.array([m.specular_color for m in materials], dtype=np.float64)
    column = lambda name: np.array([getattr(m, name) for m in materials], dtype=np.float64)  # noqa: E731
    lit = np.ones((len(materials), 1)) if unlit is None else (~unlit)[:, None].astype(np.float64)
    return SurfaceTable(
        names=names,
        ambient=np.where(lit > 0, ia * column("ka")[:, None] * od, od),
        diffuse=column("kd")[:, None] * od * lit,
        specular=column("ks")[:, None] * os_ * lit,
        m=column("m"),
        face_parts=face_parts,
        corner_colors=corner_colors,
        emission=emission if emission is not None and emission.any() else None,
        textures=textures,
        corner_uvs=corner_uvs,
    )


def resolve_surfaces(scene: Scene, mesh: Mesh) -> SurfaceTable:
    """The per-part table of ``mesh`` under ``scene``: one row where one material covers the mesh;
    back faces culled where the file's parts are all single-sided (with ``material.source: "file"``)."""
    table = _resolved(scene, mesh)
    files = mesh.materials
    single = files is not None and all(part.double_sided is False for part in files.parts)
    return replace(table, cull_back=True) if single and scene.material.source == "file" else table


def _resolved(scene: Scene, mesh: Mesh) -> SurfaceTable:
    files = mesh.materials
    from_file = files is not None and scene.material.source == "file"
    if files is None or (not from_file and not scene.parts):
        return one_row("scene", scene.material, scene.ambient, mesh.triangle_count)
    materials = [part_material(scene, part, scene.parts.get(part.name)) for part in files.parts]
    tinted = from_file and files.corner_colors is not None
    textured = from_file and files.textured
    unlit = from_file and any(part.unlit or part.emission for part in files.parts)
    if not tinted and not textured and not unlit and all(m == materials[0] for m in materials):
        return one_row(files.parts[0].name, materials[0], scene.ambient, mesh.triangle_count)
    return _table(
        tuple(part.name for part in files.parts), materials, np.asarray(scene.ambient, dtype=np.float64),
        files.face_parts,
        corner_colors=files.corner_colors if tinted else None,
        textures=part_textures(scene.output, mesh) if textured else (),
        corner_uvs=files.corner_uvs if textured else None,
        unlit=np.array([bool(from_file and part.unlit) for part in files.parts]),
        emission=np.array([part.emission if from_file and part.emission else (0.0, 0.0, 0.0)
                           for part in files.parts], dtype=np.float64),
    )


def brightest_texel(key: tuple[str, int], texels: np.ndarray) -> tuple[float, float, float]:
    """The largest texel per channel of ``texels`` (sRGB bytes) in linear light, cached by the
    texels' ``key`` (content hash, reduction) as the texels are: a tone ``fit`` bound's Od."""

    def make() -> tuple[float, float, float]:
        top = srgb_to_linear(texels[..., :3].reshape(-1, 3).max(axis=0) / 255.0)
        return float(top[0]), float(top[1]), float(top[2])

    return _brightest.get_or_make(key, make, lambda _: 64)


def texture_side(out: Output, uvs: np.ndarray) -> int:
    """The texels a part's texture needs along its longer side (the rule in the module docstring);
    ``uvs`` (n, 2): the part's texture coordinates."""
    extent = float(np.ptp(uvs, axis=0).max()) if len(uvs) else 1.0
    return int(np.ceil(max(out.width, out.height) / max(extent, MIN_UV_EXTENT)))


def part_textures(out: Output, mesh: Mesh) -> tuple[PartTexture | None, ...]:
    """Each part's texture decoded for ``out`` (None: the part has none)."""
    files = mesh.materials
    assert files is not None and files.corner_uvs is not None
    textures: list[PartTexture | None] = []
    for index in range(len(files.parts)):
        texture = files.texture_of(index)
        if texture is None:
            textures.append(None)
            continue
        side = texture_side(out, files.corner_uvs[files.face_parts == index].reshape(-1, 2))
        key = (texture.digest, reduction(texture, side))
        part = files.parts[index]
        texels = decoded_texels(texture, side)
        textures.append(PartTexture(texels, key, texture.sampler, part.alpha_cutoff,
                                    1.0 if part.opacity is None else part.opacity,
                                    brightest_texel(key, texels)))
    return tuple(textures)
