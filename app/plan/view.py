"""Camera geometry in float64: view and projection matrices, shared by the GL renderer and the
numpy reference so both see exactly the same pixels.

Conventions: normalised object space (the mesh inside the unit sphere at the origin), right-handed,
+Y up, OpenGL clip space (NDC z in [-1, 1]), window y pointing up (row 0 of a read-back image is
the bottom; images returned by Facet are flipped to top-first).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from app.scene import Camera

FRAME_MARGIN = 1.05  # the bounding sphere fills 1/1.05 of the shorter image side


@dataclass(frozen=True)
class View:
    eye: np.ndarray  # (3,) viewer position, normalised space
    target: np.ndarray  # (3,)
    view: np.ndarray  # (4,4) world -> eye
    proj: np.ndarray  # (4,4) eye -> clip
    near: float
    far: float
    width: int
    height: int
    orthographic: bool
    center_depth: float  # eye-space depth of the bounding-sphere centre

    @property
    def view_dir(self) -> np.ndarray:
        """Unit vector from the target towards the eye (the infinite viewer's V)."""
        d = self.eye - self.target
        return d / np.linalg.norm(d)

    @property
    def mvp(self) -> np.ndarray:
        return self.proj @ self.view

    def depth_range(self) -> tuple[float, float]:
        """Eye-space depths of the bounding sphere's nearest and farthest points."""
        return self.center_depth - 1.0, self.center_depth + 1.0


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    f = target - eye
    f = f / np.linalg.norm(f)
    s = np.cross(f, up)
    s = s / np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y: float, aspect: float, near: float, far: float) -> np.ndarray:
    t = 1.0 / math.tan(fov_y / 2.0)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = t / aspect, t
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(half_w: float, half_h: float, near: float, far: float) -> np.ndarray:
    m = np.eye(4)
    m[0, 0], m[1, 1] = 1.0 / half_w, 1.0 / half_h
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


def orbit_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    return np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])


def make_view(camera: Camera, width: int, height: int, to_normalized=None) -> View:
    """Frame the unit bounding sphere, or honour an explicit eye/target.

    ``to_normalized`` maps points given in mesh units to normalised space (coordinates="mesh").
    """
    aspect = width / height
    half_fov = math.radians(camera.fov) / 2.0
    fit_half = math.atan(math.tan(half_fov) * min(1.0, aspect))  # the narrower half-angle
    convert = to_normalized or (lambda p: np.asarray(p, dtype=np.float64))
    target = convert(camera.target) if camera.target is not None else np.zeros(3)
    up = np.asarray(camera.up, dtype=np.float64)
    if camera.eye is not None:
        eye = convert(camera.eye)
    else:
        direction = orbit_direction(camera.azimuth, camera.elevation)
        if camera.projection == "perspective":
            distance = FRAME_MARGIN / math.sin(fit_half)
        else:
            distance = 3.0
        eye = target + direction * distance
        if abs(camera.elevation) > 89.999:  # looking straight down/up: pick a stable up
            up = np.array([0.0, 0.0, -1.0 if camera.elevation > 0 else 1.0])
    view = look_at(eye, target, up)
    center_depth = float(-(view @ np.array([0.0, 0.0, 0.0, 1.0]))[2])
    near = max(center_depth - 1.0, 0.0) * 0.98
    far = (center_depth + 1.0) * 1.02
    near = max(near, far * 1e-5)
    if camera.projection == "perspective":
        tan_half = math.tan(half_fov) / camera.zoom
        proj = perspective(2.0 * math.atan(tan_half), aspect, near, far)
    else:
        extent = FRAME_MARGIN / camera.zoom
        half_h = extent / min(1.0, aspect)
        proj = orthographic(half_h * aspect, half_h, near, far)
    return View(
        eye, target, view, proj, near, far, width, height, camera.projection == "orthographic", center_depth
    )
