"""The scene's material, lights, viewer and depth cue resolved to numbers in normalised space.

Pure float64 data shared by the GL renderer (uploaded as uniforms and a light buffer) and by the
numpy reference, so both evaluate exactly the same equations on exactly the same inputs.
Directional lights come first, then point lights (the shader loops over each kind separately).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from app.plan.surfaces import SurfaceTable
from app.plan.view import View
from app.scene import Material, Scene


def uses_specular(
    scene: Scene, material: Material | None = None, surfaces: SurfaceTable | None = None
) -> bool:
    """Whether the specular term can be non-zero: some light, and Ks > 0 with Os not black (in
    ``material``, default the scene's, or in any part of ``surfaces``)."""
    if not scene.lights:
        return False
    if surfaces is not None:
        return surfaces.uses_specular
    mat = material or scene.material
    return mat.ks > 0.0 and max(mat.specular_color) > 0.0


@dataclass(frozen=True)
class Lighting:
    specular: bool  # the specular term is used (uses_specular); False: diffuse and ambient only
    specular_model: Literal["phong", "blinn"]  # R.V or N.H
    viewer_local: bool  # V per point (True) or the constant view_dir (an infinite viewer)
    ambient_term: np.ndarray  # (3,) Ia * Ka * Od
    diffuse_color: np.ndarray  # (3,) Kd * Od
    specular_color: np.ndarray  # (3,) Ks * Os
    m: float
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
    surfaces: SurfaceTable | None = None  # per-part materials (then the colours above are unused)
    fit_factor: np.ndarray | None = None  # (3,) tone "fit": the colours were scaled by this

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
    scene: Scene,
    view: View,
    center: np.ndarray,
    radius: float,
    material: Material | None = None,
    surfaces: SurfaceTable | None = None,
) -> Lighting:
    """``center``/``radius``: the mesh's bounding sphere in file units (for coordinates="mesh");
    ``material``: the one material of the mesh (default the scene's), or ``surfaces`` per part."""
    mat = material or scene.material
    od, os_ = np.asarray(mat.diffuse_color), np.asarray(mat.specular_color)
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
        specular=uses_specular(scene, mat, surfaces),
        specular_model=scene.specular_model,
        viewer_local=scene.viewer == "local",
        ambient_term=np.asarray(scene.ambient) * mat.ka * od,
        diffuse_color=mat.kd * od,
        specular_color=mat.ks * os_,
        m=float(mat.m),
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
        surfaces=surfaces,
    )


def intensity_bound(lighting: Lighting) -> np.ndarray:
    """(3,) per channel, the largest intensity the scene can produce anywhere on the mesh's
    bounding sphere: Ia·Ka·Od + Σ max f_att·Ip·(Kd·Od + Ks·Os), the largest over the parts (with
    each part's brightest corner colour multiplying its Od). Point lights attenuate least at the
    sphere's nearest point to them."""
    table = lighting.surfaces
    if table is not None:
        tint = table.brightest_tints()  # (P, 3): corner colours darken Od, by at least this much
        ambient, diffuse, specular = table.ambient * tint, table.diffuse * tint, table.specular
    else:
        ambient = lighting.ambient_term[None, :]
        diffuse, specular = lighting.diffuse_color[None, :], lighting.specular_color[None, :]
    reflect = diffuse + (specular if lighting.specular else 0.0)  # (P, 3)
    nearest = np.maximum(np.linalg.norm(lighting.positions, axis=1) - 1.0, 0.0) * lighting.distance_scale
    c = lighting.attenuations
    denom = c[:, 0] + nearest * (c[:, 1] + nearest * c[:, 2])
    f_att = np.where(denom <= 1.0, 1.0, 1.0 / np.maximum(denom, 1.0))
    light = lighting.directional_colors.sum(axis=0) + (lighting.point_colors * f_att[:, None]).sum(axis=0)
    return np.asarray((ambient + reflect * light[None, :]).max(axis=0), dtype=np.float64)


def fit_to_one(lighting: Lighting) -> Lighting:
    """Tone ``fit``, the lecture's "choose the coefficients appropriately": the colours scaled so
    that the largest channel of ``intensity_bound`` is 1 (one factor for all channels, so hues stay
    as they are; none where the bound is 0)."""
    peak = float(intensity_bound(lighting).max())
    factor = np.full(3, 1.0 / peak if peak > 0.0 else 1.0)
    surfaces = lighting.surfaces
    if surfaces is not None:
        surfaces = replace(surfaces, ambient=surfaces.ambient * factor, diffuse=surfaces.diffuse * factor,
                           specular=surfaces.specular * factor)
    return replace(
        lighting,
        ambient_term=lighting.ambient_term * factor,
        diffuse_color=lighting.diffuse_color * factor,
        specular_color=lighting.specular_color * factor,
        surfaces=surfaces,
        fit_factor=factor,
    )
