"""The scene's material, lights, viewer and depth cue resolved to numbers in normalised space.

Pure float64 data shared by the GL renderer (uploaded as uniforms and a light buffer) and by the
numpy reference, so both evaluate exactly the same equations on exactly the same inputs.
Directional lights come first, then point lights (the shader loops over each kind separately).
The materials are one ``SurfaceTable`` (app/plan/surfaces.py) for every mesh, one row where one
material covers it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from app.plan.surfaces import SurfaceTable, one_row
from app.plan.tone_bound import directional_peak
from app.plan.view import View
from app.scene import Scene


def uses_specular(scene: Scene, table: SurfaceTable | None = None) -> bool:
    """Whether the specular term can be non-zero: some light, and Ks > 0 with Os not black in some
    row of ``table`` (default: the scene's material)."""
    table = table if table is not None else one_row("scene", scene.material, scene.ambient, 0)
    return bool(scene.lights) and table.uses_specular


@dataclass(frozen=True)
class Lighting:
    specular: bool  # the specular term is used (uses_specular); False: diffuse and ambient only
    specular_model: Literal["phong", "blinn"]  # R.V or N.H
    viewer_local: bool  # V per point (True) or the constant view_dir (an infinite viewer)
    table: SurfaceTable  # the materials, per part (one row where one material covers the mesh)
    directions: np.ndarray  # (nd, 3) unit vectors towards directional lights
    directional_colors: np.ndarray  # (nd, 3)
    positions: np.ndarray  # (np, 3) point light positions, normalised space
    point_colors: np.ndarray  # (np, 3)
    attenuations: np.ndarray  # (np, 3) c1, c2, c3
    distance_scale: float  # normalised distance * distance_scale = distance in attenuation units
    eye: np.ndarray  # (3,)
    view_dir: np.ndarray  # (3,) unit, towards the viewer
    cue_color: np.ndarray | None  # (3,) I_dc, None when depth cueing is off
    cue_depth: tuple[float, float]  # eye-space depths of s_front and s_back
    cue_s: tuple[float, float]  # s_front, s_back
    fit_factor: np.ndarray | None = None  # (3,) tone "fit": the colours were scaled by this

    @property
    def surfaces(self) -> SurfaceTable | None:
        """The table where it has more than one material (drawn per vertex), else None (uniforms)."""
        return None if self.table.uniform else self.table

    # the one material of a uniform table (with several rows: the largest of each, for bounds)
    @property
    def ambient_term(self) -> np.ndarray:
        """(3,) Ia * Ka * Od"""
        return np.asarray(self.table.ambient.max(axis=0))

    @property
    def diffuse_color(self) -> np.ndarray:
        """(3,) Kd * Od"""
        return np.asarray(self.table.diffuse.max(axis=0))

    @property
    def specular_color(self) -> np.ndarray:
        """(3,) Ks * Os"""
        return np.asarray(self.table.specular.max(axis=0))

    @property
    def m(self) -> float:
        """The exponent of the shiniest row."""
        return float(self.table.m[int(np.argmax(self.table.specular.max(axis=1)))])

    def light_buffer(self) -> np.ndarray:
        """(n, 12) float32 rows: position/direction (w = 1 for points), colour, attenuation."""
        nd, npnt = len(self.directions), len(self.positions)
        rows = np.zeros((nd + npnt, 12), dtype=np.float64)
        rows[:nd, 0:3] = self.directions
        rows[:nd, 4:7] = self.directional_colors
        rows[nd:, 0:3] = self.positions
        rows[nd:, 3] = 1.0
        rows[nd:, 4:7] = self.point_colors
        rows[nd:, 8:11] = self.attenuations
        return rows.astype(np.float32)


def _rows(values: list[tuple[float, float, float]]) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).reshape(-1, 3)


def resolve_lighting(
    scene: Scene, view: View, center: np.ndarray, radius: float, table: SurfaceTable | None = None
) -> Lighting:
    """``center``/``radius``: the mesh's bounding sphere in file units (for coordinates="mesh");
    ``table``: the mesh's materials (app/plan/surfaces.py; default the scene's one material)."""
    table = table if table is not None else one_row("scene", scene.material, scene.ambient, 0)
    in_mesh_units = scene.coordinates == "mesh"
    directional = [light for light in scene.lights if light.type == "directional"]
    points = [light for light in scene.lights if light.type == "point"]
    directions = _rows([light.direction for light in directional])
    directions = (
        directions / np.linalg.norm(directions, axis=1, keepdims=True) if len(directions) else directions
    )
    positions = _rows([light.position for light in points])
    if in_mesh_units:
        positions = (positions - center) / radius
    cue = scene.depth_cue
    near, far = view.depth_range()
    if cue is not None:
        cue_depth = (near + cue.front * (far - near), near + cue.back * (far - near))
        cue_s = (cue.s_front, cue.s_back)
    else:
        cue_depth, cue_s = (near, far), (1.0, 1.0)
    return Lighting(
        specular=uses_specular(scene, table),
        specular_model=scene.specular_model,
        viewer_local=scene.viewer == "local",
        table=table,
        directions=directions,
        directional_colors=_rows([light.color for light in directional]),
        positions=positions,
        point_colors=_rows([light.color for light in points]),
        attenuations=_rows([light.attenuation for light in points]),
        distance_scale=radius if in_mesh_units else 1.0,
        eye=view.eye,
        view_dir=view.view_dir,
        cue_color=np.asarray(cue.color, dtype=np.float64) if cue is not None else None,
        cue_depth=cue_depth,
        cue_s=cue_s,
    )


def viewer_cone(lighting: Lighting) -> tuple[np.ndarray, float]:
    """V at every point of the mesh's bounding sphere (radius 1 about the origin): within the
    returned angle (radians) of the returned unit vector; an infinite viewer's V is one vector."""
    if not lighting.viewer_local:
        return lighting.view_dir, 0.0
    distance = float(np.linalg.norm(lighting.eye))
    if distance <= 1.0:
        return lighting.view_dir, float(np.pi)  # the eye inside the sphere: V can be anything
    return lighting.eye / distance, float(np.arcsin(1.0 / distance))


def intensity_bound(lighting: Lighting, tight: bool = True) -> np.ndarray:
    """(3,) per channel, the largest intensity the scene can produce anywhere on the mesh's
    bounding sphere, the largest over the parts: Ia·Ka·Od + E + the directional lights' most over
    unit normals (app/plan/tone_bound.py) + Σ max f_att·Ip·(Kd·Od + Ks·Os) of the point lights.
    Od is multiplied by each part's brightest corner colour and brightest texel (linear; a filtered
    texel is an average of texels). Point lights attenuate least at the sphere's nearest point to
    them. Never above the plain bound, every light at normal incidence (``tight=False``: that one)."""
    table = lighting.table
    tint = table.brightest_tints() * table.brightest_texels()  # (P, 3): what Od is at most multiplied by
    ambient = table.ambient * tint + table.emissions()  # E is added unlit: at most itself
    diffuse = table.diffuse * tint
    specular = table.specular if lighting.specular else np.zeros_like(table.specular)
    nearest = np.maximum(np.linalg.norm(lighting.positions, axis=1) - 1.0, 0.0) * lighting.distance_scale
    c = lighting.attenuations
    denom = c[:, 0] + nearest * (c[:, 1] + nearest * c[:, 2])
    f_att = np.where(denom <= 1.0, 1.0, 1.0 / np.maximum(denom, 1.0))
    points = (lighting.point_colors * f_att[:, None]).sum(axis=0)
    plain = (diffuse + specular) * (lighting.directional_colors.sum(axis=0) + points)[None, :]
    if not tight:
        return np.asarray((ambient + plain).max(axis=0), dtype=np.float64)
    view, cone = viewer_cone(lighting)
    directional = directional_peak(lighting.directions, lighting.directional_colors, view, cone,
                                   lighting.specular_model, diffuse, specular, table.m)
    tight = directional + (diffuse + specular) * points[None, :]
    return np.asarray((ambient + np.minimum(plain, tight)).max(axis=0), dtype=np.float64)


def fit_to_one(lighting: Lighting) -> Lighting:
    """Tone ``fit``, the lecture's "choose the coefficients appropriately": the colours scaled so
    that the largest channel of ``intensity_bound`` is 1 (one factor for all channels, so hues stay
    as they are; none where the bound is 0)."""
    peak = float(intensity_bound(lighting).max())
    factor = np.full(3, 1.0 / peak if peak > 0.0 else 1.0)
    table = lighting.table
    emission = None if table.emission is None else table.emission * factor
    table = replace(table, ambient=table.ambient * factor, diffuse=table.diffuse * factor,
                    specular=table.specular * factor, emission=emission)
    return replace(lighting, table=table, fit_factor=factor)
