"""The scene's material, lights, viewer and depth cue resolved to numbers in normalised space.

Pure float64 data shared by the GL renderer (uploaded as uniforms and a light buffer) and by the
numpy reference, so both evaluate exactly the same equations on exactly the same inputs.
Directional lights come first, then point lights (the shader loops over each kind separately).
"""

from __future__ import annotations

from dataclasses import dataclass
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
