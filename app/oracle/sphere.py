"""Ground truth for spheres: the exact ray-sphere hit and exact normal per pixel, lit in float64
(DESIGN.md section 6). Rays go through pixel centres."""

from __future__ import annotations

import numpy as np

from app.oracle.illumination import depth_cue, illuminate
from app.oracle.reference import ReferenceImage
from app.plan import View, make_view, resolve_lighting
from app.scene import Scene


def pixel_rays(view: View, wx: np.ndarray, wy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rays (origins on the near plane, unit directions) through window points (pixels, y up)."""
    ndc = np.c_[wx / view.width * 2 - 1, wy / view.height * 2 - 1]
    inverse = np.linalg.inv(view.mvp)
    near = np.c_[ndc, -np.ones(len(ndc)), np.ones(len(ndc))] @ inverse.T
    far = np.c_[ndc, np.ones(len(ndc)), np.ones(len(ndc))] @ inverse.T
    origin = near[:, :3] / near[:, 3:]
    direction = far[:, :3] / far[:, 3:] - origin
    return origin, direction / np.linalg.norm(direction, axis=1, keepdims=True)


def intersect_sphere(origin: np.ndarray, direction: np.ndarray, center=(0.0, 0.0, 0.0), radius: float = 1.0):
    """(hit mask, nearest hit points P for the hits) of rays against an exact sphere."""
    oc = origin - np.asarray(center)
    b = np.einsum("ij,ij->i", oc, direction)
    disc = b * b - (np.einsum("ij,ij->i", oc, oc) - radius * radius)
    hit = disc >= 0
    t = -b[hit] - np.sqrt(disc[hit])
    return hit, origin[hit] + t[:, None] * direction[hit]


def analytic_sphere(scene: Scene, center=(0.0, 0.0, 0.0), radius: float = 1.0) -> ReferenceImage:
    """Ground truth: the exact sphere (normalised space) lit per pixel, rays through pixel centres."""
    out = scene.output
    width, height = out.width, out.height
    view = make_view(scene.camera, width, height)
    lighting = resolve_lighting(scene, view, np.zeros(3), 1.0)
    xs, ys = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    hit, P = intersect_sphere(*pixel_rays(view, xs.ravel(), ys.ravel()), center, radius)
    N = (P - np.asarray(center)) / radius
    I = illuminate(lighting, P, N)
    eye_depth = -(np.c_[P, np.ones(len(P))] @ view.view.T)[:, 2]
    I = depth_cue(lighting, I, eye_depth)
    rgb = np.zeros((height * width, 3))
    rgb[hit] = I
    depth = np.full(height * width, np.inf)
    depth[hit] = eye_depth
    return ReferenceImage(
        rgb.reshape(height, width, 3)[::-1],
        hit.astype(np.float64).reshape(height, width)[::-1],
        depth.reshape(height, width)[::-1],
    )
