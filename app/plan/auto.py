"""``shading: "auto"``: the cheapest mode (flat < gouraud < phong) whose error, as predicted by a
measured table, stays within ``scene.error_budget`` (RMSE in 8-bit levels).

The table (``app/auto_table.json``, made by ``scripts/make_auto_table.py``) holds the RMSE of each
mode against the analytic sphere, over the pixels inside the silhouette, for icospheres of growing
normal spread θ and lights at growing angles from the view direction: a diffuse part per unit
Kd·Od·Ip and a specular part per unit Ks·Os·Ip for a grid of exponents m. The error of a mode is
linear in those amplitudes (before clamping; summing the lights' errors bounds the RMSE of their
sum), so a scene's error is predicted per face and light from these features and aggregated as an
RMS weighted by on-screen area:

- θ_geo, how much the true surface normal turns across a face: the largest angle between its
  vertex normals and its face normal, but at most K times the largest angle to a neighbouring face
  normal across edges up to the crease/feature angle (a cube's edges are creases, not coarse
  tessellation: its faces are flat, θ_geo = 0);
- θ_err, how much the vertex normals turn beyond that (normals smoothed across hard edges): an
  error Gouraud and Phong shading make and flat shading does not;
- the turn of L (point lights) and V (local viewer) across a face, its circumradius over the
  distance, added to θ (halved for the specular term, whose R turns twice as fast as N);
- Blinn's N·H with exponent m behaves like Phong's R·V with about m/4.

MSAA is not chosen here: it changes only silhouette pixels, which the budget does not cover
(``facet bench accuracy`` reports its coverage error); ``output.samples`` is applied as requested.
The triangle size in pixels is reported but does not enter the prediction: measured at fixed θ the
RMSE changes by < 2 % between 128² and 512² (the table's ``size_check``).
"""

from __future__ import annotations

import functools
import json
import math
from collections import OrderedDict
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

from app.mesh.load import Mesh, face_normals, vertex_normals
from app.plan.lighting import resolve_lighting
from app.plan.variants import Shading
from app.plan.view import make_view
from app.scene.contract import Normals, Scene

MODES: tuple[Shading, ...] = ("flat", "gouraud", "phong")
DEFAULT_SAFETY = 1.25  # without a validated factor in the table
FEATURE_ANGLE = 60.0  # degrees: sharper edges are creases (unless normals.crease_angle says otherwise)
EXCESS = 1.5  # vertex normals turning up to EXCESS * theta_geo are explained by the surface's curvature
MAX_FACES = 20_000  # faces sampled for the per-scene part of the prediction
BLINN_EXPONENT_SCALE = 0.25
SRGB_SLOPE = 1.7  # slope of the sRGB curve at I = 0.1, applied to predictions when srgb is on
_CACHE_SIZE = 16


_override: dict[str, Any] | None = None


@functools.cache
def _shipped_table() -> dict[str, Any]:
    return json.loads(resources.files("app.plan").joinpath("auto_table.json").read_text())


def load_table() -> dict[str, Any]:
    return _override if _override is not None else _shipped_table()


def use_table(table: dict[str, Any] | None) -> None:
    """Predict from ``table`` instead of the shipped one (None: back to it); for the table script."""
    global _override
    _override = table
    _features.clear()


def safety(mode: str) -> float:
    """A mode qualifies when safety(mode) * its predicted RMSE <= the budget. The factors are
    measured by ``scripts/make_auto_table.py`` on meshes neither in the table nor in the tests."""
    return float(load_table().get("safety", {}).get(mode, DEFAULT_SAFETY))


# -- mesh features (cached per mesh content and normal options) -----------------------------


@dataclass(frozen=True)
class MeshFeatures:
    centroids: np.ndarray  # (F, 3) normalised space
    circumradius: np.ndarray  # (F,) largest centroid-corner distance
    theta_geo: np.ndarray  # (F,) degrees
    theta_err: np.ndarray  # (F,) degrees


def max_smooth_dihedral(faces: np.ndarray, normals: np.ndarray, feature_deg: float) -> np.ndarray:
    """Per face, the largest angle (degrees, unsigned: winding-independent) between its normal and
    a neighbour's across a shared edge, counting only edges up to ``feature_deg``."""
    f = len(faces)
    edges = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], axis=2).reshape(-1, 2), axis=1)
    owner = np.repeat(np.arange(f), 3)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    edges, owner = edges[order], owner[order]
    same = np.all(edges[1:] == edges[:-1], axis=1)
    a, b = owner[:-1][same], owner[1:][same]
    cos = np.abs(np.einsum("ij,ij->i", normals[a], normals[b]))
    angle = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    degenerate = ~(np.any(normals[a] != 0, axis=1) & np.any(normals[b] != 0, axis=1))
    angle = np.where((angle <= feature_deg) & ~degenerate, angle, 0.0)
    out = np.zeros(f)
    np.maximum.at(out, a, angle)
    np.maximum.at(out, b, angle)
    return out


def compute_features(mesh: Mesh, normals: Normals, k_dihedral: float) -> MeshFeatures:
    fn, _ = face_normals(mesh.vertices, mesh.faces)
    corners = mesh.vertices[mesh.faces]
    centroids = corners.mean(axis=1)
    circumradius = np.sqrt(((corners - centroids[:, None, :]) ** 2).sum(axis=2)).max(axis=1)
    feature = normals.crease_angle if normals.crease_angle is not None else FEATURE_ANGLE
    dihedral = max_smooth_dihedral(mesh.faces, fn, feature)
    _, vn, vf = vertex_normals(
        mesh, weighting=normals.weighting, crease_angle=normals.crease_angle, recompute=normals.recompute
    )
    cos = np.abs(np.einsum("fkc,fc->fk", vn[vf], fn))
    theta_vn = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))).max(axis=1)
    theta_vn = np.where(np.any(fn != 0, axis=1), theta_vn, 0.0)
    theta_geo = np.minimum(theta_vn, k_dihedral * dihedral)
    theta_err = np.maximum(theta_vn - EXCESS * theta_geo, 0.0)
    return MeshFeatures(centroids, circumradius, theta_geo, theta_err)


_features: OrderedDict[tuple, MeshFeatures] = OrderedDict()


def mesh_features(mesh: Mesh, normals: Normals) -> MeshFeatures:
    key = (mesh.content_hash, normals)
    cached = _features.get(key)
    if cached is None:
        cached = compute_features(mesh, normals, float(load_table()["k_dihedral"]))
        _features[key] = cached
        while len(_features) > _CACHE_SIZE:
            _features.popitem(last=False)
    else:
        _features.move_to_end(key)
    return cached


# -- the table ------------------------------------------------------------------------------


def _extrapolated(theta: np.ndarray, grid: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Piecewise linear in θ through (0, 0) and the grid; proportional beyond the last point."""
    inside = np.interp(theta, grid, values)
    beyond = values[-1] * theta / grid[-1]
    return np.where(theta > grid[-1], beyond, inside)


def angle_weights(angles: np.ndarray, amplitudes: np.ndarray) -> np.ndarray:
    """Summed amplitude of the lights at each of the table's light angles (linear interpolation
    between neighbouring angles, clamped at the ends), so that Σ_lights amp·E(angle) = Σ_k w_k E_k."""
    grid = np.asarray(load_table()["light_angle"], dtype=np.float64)
    weights = np.zeros(len(grid))
    for angle, amp in zip(np.clip(angles, grid[0], grid[-1]), amplitudes, strict=True):
        k = min(int(np.searchsorted(grid, angle, side="right")) - 1, len(grid) - 2)
        t = (angle - grid[k]) / (grid[k + 1] - grid[k])
        weights[k] += amp * (1.0 - t)
        weights[k + 1] += amp * t
    return weights


def diffuse_error(mode: str, theta: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σ_k weights[k] · (RMSE per unit Kd·Od·Ip of ``mode`` at normal turn θ, light angle k)."""
    t = load_table()
    grid = np.asarray(t["theta"])
    rows = np.asarray(t["diffuse"][mode])  # (angle, theta)
    return sum(
        (w * _extrapolated(theta, grid, row) for w, row in zip(weights, rows, strict=True) if w),
        np.zeros_like(theta),
    )


def specular_error(mode: str, theta: np.ndarray, m: float, weights: np.ndarray) -> np.ndarray:
    """Like diffuse_error, per unit Ks·Os·Ip, for specular exponent m (interpolated in log(1 + m))."""
    t = load_table()
    grid, grid_m = np.asarray(t["theta"]), np.log1p(np.asarray(t["m"], dtype=np.float64))
    x = math.log1p(min(max(m, 0.0), float(t["m"][-1])))
    out = np.zeros_like(theta)
    for w, table in zip(weights, np.asarray(t["specular"][mode]), strict=True):  # table: (theta, m)
        if w:
            at_m = np.array([np.interp(x, grid_m, row) for row in table])
            out += w * _extrapolated(theta, grid, at_m)
    return out


# -- prediction -----------------------------------------------------------------------------


@dataclass
class Prediction:
    rmse: dict[str, float]  # predicted RMSE (8-bit levels) per mode
    triangle_px: float  # median projected edge length of the visible faces, pixels
    theta_geo: float  # area-weighted mean normal turn per face, degrees
    theta_err: float  # area-weighted mean excess turn of the vertex normals, degrees
    visible_faces: int


def _sample(n: int) -> np.ndarray:
    return np.arange(n) if n <= MAX_FACES else np.linspace(0, n - 1, MAX_FACES).astype(np.int64)


def _tone_factor(scene: Scene, peak: float) -> float:
    out = scene.output
    if out.tone == "log":
        factor = out.log_k / math.log1p(out.log_k)
    elif out.tone == "normalize":
        factor = 1.0 / peak if peak > 0 else 1.0
    else:
        factor = 1.0
    if out.srgb:
        factor *= SRGB_SLOPE
    if scene.depth_cue is not None:
        factor *= max(scene.depth_cue.s_front, scene.depth_cue.s_back)
    return factor


def predict(scene: Scene, mesh: Mesh) -> Prediction:
    feats = mesh_features(mesh, scene.normals)
    idx = _sample(mesh.triangle_count)
    faces = mesh.faces[idx]
    out = scene.output
    view = make_view(scene.camera, out.width, out.height, mesh.to_normalized)
    clip = np.c_[mesh.vertices, np.ones(len(mesh.vertices))] @ view.mvp.T
    w = clip[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        win = (clip[:, :2] / w[:, None] + 1.0) * 0.5 * np.array([out.width, out.height])
    p = win[faces]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    in_front = np.all(w[faces] > 0, axis=1) & np.isfinite(area)
    weight = np.where(in_front, np.maximum(area, 0.0) if mesh.closed else np.abs(area), 0.0)
    visible = weight > 0
    if not visible.any():
        return Prediction({m: 0.0 for m in MODES}, 0.0, 0.0, 0.0, 0)
    edge_px = (
        np.linalg.norm(e1, axis=1) + np.linalg.norm(e2, axis=1) + np.linalg.norm(p[:, 2] - p[:, 1], axis=1)
    ) / 3

    lighting = resolve_lighting(scene, view, mesh.center, mesh.radius)
    mat = scene.material
    has_spec = mat.ks > 0 and max(mat.specular_color) > 0 and bool(scene.lights)
    kd = mat.kd * max(mat.diffuse_color)
    ks = mat.ks * max(mat.specular_color) if has_spec else 0.0
    m_eff = mat.m * (BLINN_EXPONENT_SCALE if scene.specular_model == "blinn" else 1.0)
    v = lighting.view_dir

    def angles(directions: np.ndarray) -> np.ndarray:
        unit = directions / np.maximum(np.linalg.norm(directions, axis=1, keepdims=True), 1e-300)
        return np.degrees(np.arccos(np.clip(unit @ v, -1.0, 1.0)))

    w_dir = angle_weights(angles(lighting.directions), lighting.directional_colors.max(axis=1, initial=0.0))
    w_pt = angle_weights(angles(lighting.positions), lighting.point_colors.max(axis=1, initial=0.0))
    w_all = w_dir + w_pt

    centroids, radius = feats.centroids[idx], feats.circumradius[idx]
    theta, theta_err = feats.theta_geo[idx], feats.theta_err[idx]
    turn_l = np.zeros(len(idx))
    for start in range(0, len(lighting.positions), 64):
        pos = lighting.positions[start : start + 64]
        dist = np.linalg.norm(centroids[:, None, :] - pos[None, :, :], axis=2).min(axis=1)
        turn_l = np.maximum(turn_l, np.degrees(np.arctan2(radius, dist)))
    turn_v = np.zeros(len(idx))
    if scene.viewer == "local" and has_spec:
        turn_v = np.degrees(np.arctan2(radius, np.linalg.norm(lighting.eye[None, :] - centroids, axis=1)))

    peak = float(lighting.ambient_term.max()) + float(w_all.sum()) * (kd + ks)
    factor = _tone_factor(scene, peak)
    rmse: dict[str, float] = {}
    for mode in MODES:
        err = kd * diffuse_error(mode, theta, w_dir) + ks * specular_error(
            mode, theta + turn_v / 2, m_eff, w_dir
        )
        if w_pt.any():
            err += kd * diffuse_error(mode, theta + turn_l, w_pt)
            err += ks * specular_error(mode, theta + (turn_l + turn_v) / 2, m_eff, w_pt)
        if mode != "flat":  # vertex normals smoothed beyond the surface's curvature
            err += kd * diffuse_error("flat", theta_err, w_all) + ks * specular_error(
                "flat", theta_err, m_eff, w_all
            )
        err = err * factor
        rmse[mode] = float(np.sqrt(np.sum(weight * err * err) / np.sum(weight)))
    wsum = float(weight.sum())
    return Prediction(
        rmse,
        float(np.median(edge_px[visible])),
        float(np.sum(weight * theta) / wsum),
        float(np.sum(weight * theta_err) / wsum),
        int(visible.sum()),
    )


def choose_shading(scene: Scene, mesh: Mesh) -> tuple[Shading, str]:
    """(mode, reason). An explicit mode is returned as asked."""
    if scene.shading != "auto":
        return scene.shading, "requested"
    budget = scene.error_budget
    pred = predict(scene, mesh)
    if pred.visible_faces == 0:
        return "flat", "auto: flat, the mesh is not in view"
    summary = ", ".join(f"{m} {pred.rmse[m]:.2g}" for m in MODES)
    features = (
        f"normal turn {pred.theta_geo:.2g} deg/face, triangles {pred.triangle_px:.3g} px, "
        f"Ks {scene.material.ks:g}, m {scene.material.m:g}"
    )
    if pred.theta_err > 0.5:
        features += f", vertex normals smoothed across creases by {pred.theta_err:.2g} deg"
    detail = f"(predicted {summary}; {features})"
    for mode in MODES:
        if safety(mode) * pred.rmse[mode] <= budget:
            return mode, f"auto: {mode}, the cheapest mode predicted within RMSE {budget:g} {detail}"
    best: Shading = min(MODES, key=lambda m: pred.rmse[m])
    return best, f"auto: {best}, no mode predicted within RMSE {budget:g}, the least error {detail}"
