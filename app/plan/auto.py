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

import math
from dataclasses import dataclass

import numpy as np

from app.common.lru import ByteLRU
from app.mesh import Mesh
from app.mesh.crease import FACES_SHARE, drawn_as_faces
from app.plan import auto_table
from app.plan.auto_table import angle_weights, diffuse_error, load_table, safety, specular_error
from app.plan.lighting import Lighting
from app.plan.variants import Shading
from app.plan.view import View
from app.scene import Normals, Scene
from app.settings import MiB

MODES: tuple[Shading, ...] = ("flat", "gouraud", "phong")
FEATURE_ANGLE = 60.0  # degrees: sharper edges are creases (unless normals.crease_angle says otherwise)
EXCESS = 1.5  # vertex normals turning up to EXCESS * theta_geo are explained by the surface's curvature
MAX_FACES = 20_000  # faces sampled for the per-scene part of the prediction
BLINN_EXPONENT_SCALE = 0.25
SRGB_SLOPE = 1.7  # slope of the sRGB curve at I = 0.1, applied to predictions when srgb is on
FEATURES_CACHE_BYTES = 64 * MiB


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
    fn, _ = mesh.face_normals
    corners = mesh.vertices[mesh.faces]
    centroids = corners.mean(axis=1)
    circumradius = np.sqrt(((corners - centroids[:, None, :]) ** 2).sum(axis=2)).max(axis=1)
    feature = normals.crease_angle if normals.crease_angle is not None else FEATURE_ANGLE
    dihedral = max_smooth_dihedral(mesh.faces, fn, feature)
    smooth = mesh.vertex_normals(normals)  # the cache the vertex data uses too
    vn, vf = smooth.normals, smooth.faces
    cos = np.abs(np.einsum("fkc,fc->fk", vn[vf], fn))
    theta_vn = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0))).max(axis=1)
    theta_vn = np.where(np.any(fn != 0, axis=1), theta_vn, 0.0)
    theta_geo = np.minimum(theta_vn, k_dihedral * dihedral)
    theta_err = np.maximum(theta_vn - EXCESS * theta_geo, 0.0)
    return MeshFeatures(centroids, circumradius, theta_geo, theta_err)


_features: ByteLRU[MeshFeatures] = ByteLRU(FEATURES_CACHE_BYTES)
auto_table._on_change.append(_features.clear)  # features depend on the table's k_dihedral


def mesh_features(mesh: Mesh, normals: Normals) -> MeshFeatures:
    """compute_features, once per (mesh content, normal options)."""
    return _features.get_or_make(
        (mesh.content_hash, normals),
        lambda: compute_features(mesh, normals, float(load_table()["k_dihedral"])),
        lambda f: f.centroids.nbytes + 3 * f.circumradius.nbytes,
    )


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


def _screen_weights(mesh: Mesh, view: View, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(on-screen area weight, mean projected edge length in pixels) of the sampled faces; the
    weight is 0 for faces behind the eye, and for back faces of a closed mesh."""
    clip = np.c_[mesh.vertices, np.ones(len(mesh.vertices))] @ view.mvp.T
    w = clip[:, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        win = (clip[:, :2] / w[:, None] + 1.0) * 0.5 * np.array([view.width, view.height])
    faces = mesh.faces[idx]
    p = win[faces]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    in_front = np.all(w[faces] > 0, axis=1) & np.isfinite(area)
    weight = np.where(in_front, np.maximum(area, 0.0) if mesh.closed else np.abs(area), 0.0)
    edge_px = (
        np.linalg.norm(e1, axis=1) + np.linalg.norm(e2, axis=1) + np.linalg.norm(p[:, 2] - p[:, 1], axis=1)
    ) / 3
    return weight, edge_px


def _light_weights(lighting: Lighting) -> tuple[np.ndarray, np.ndarray]:
    """Table weights (angle_weights) of the directional and of the point lights."""
    v = lighting.view_dir

    def angles(directions: np.ndarray) -> np.ndarray:
        unit = directions / np.maximum(np.linalg.norm(directions, axis=1, keepdims=True), 1e-300)
        return np.degrees(np.arccos(np.clip(unit @ v, -1.0, 1.0)))

    w_dir = angle_weights(angles(lighting.directions), lighting.directional_colors.max(axis=1, initial=0.0))
    w_pt = angle_weights(angles(lighting.positions), lighting.point_colors.max(axis=1, initial=0.0))
    return w_dir, w_pt


def _turns(lighting: Lighting, centroids: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per face, how far L (nearest point light) and V (a local viewer, when specular) turn
    across it, in degrees: its circumradius over the distance."""
    turn_l = np.zeros(len(centroids))
    for start in range(0, len(lighting.positions), 64):
        pos = lighting.positions[start : start + 64]
        dist = np.linalg.norm(centroids[:, None, :] - pos[None, :, :], axis=2).min(axis=1)
        turn_l = np.maximum(turn_l, np.degrees(np.arctan2(radius, dist)))
    turn_v = np.zeros(len(centroids))
    if lighting.viewer_local and lighting.specular:
        turn_v = np.degrees(np.arctan2(radius, np.linalg.norm(lighting.eye[None, :] - centroids, axis=1)))
    return turn_l, turn_v


def _amplitudes(lighting: Lighting) -> tuple[float, float, float]:
    """(max Kd·Od, max Ks·Os, m) over the parts (m of the shiniest part)."""
    ks = float(lighting.specular_color.max()) if lighting.specular else 0.0
    return float(lighting.diffuse_color.max()), ks, lighting.m


def predict(scene: Scene, mesh: Mesh, view: View, lighting: Lighting) -> Prediction:
    """The RMSE each mode is predicted to make for ``scene`` (its view and lighting resolved)."""
    feats = mesh_features(mesh, scene.normals)
    idx = _sample(mesh.triangle_count)
    weight, edge_px = _screen_weights(mesh, view, idx)
    visible = weight > 0
    if not visible.any():
        return Prediction({m: 0.0 for m in MODES}, 0.0, 0.0, 0.0, 0)
    kd, ks, m = _amplitudes(lighting)
    m_eff = m * (BLINN_EXPONENT_SCALE if lighting.specular_model == "blinn" else 1.0)
    w_dir, w_pt = _light_weights(lighting)
    w_all = w_dir + w_pt
    theta, theta_err = feats.theta_geo[idx], feats.theta_err[idx]
    turn_l, turn_v = _turns(lighting, feats.centroids[idx], feats.circumradius[idx])
    factor = _tone_factor(scene, float(lighting.ambient_term.max()) + float(w_all.sum()) * (kd + ks))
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


def choose_shading(scene: Scene, mesh: Mesh, view: View, lighting: Lighting) -> tuple[Shading, str]:
    """(mode, reason) for ``shading: "auto"`` (app/plan/frame_plan.py calls it, once per render)."""
    budget = scene.error_budget
    pred = predict(scene, mesh, view, lighting)
    if pred.visible_faces == 0:
        return "flat", "auto: flat, the mesh is not in view"
    summary = ", ".join(f"{m} {pred.rmse[m]:.2g}" for m in MODES)
    features = (
        f"normal turn {pred.theta_geo:.2g} deg/face, triangles {pred.triangle_px:.3g} px, "
        f"Ks {scene.material.ks:g}, m {scene.material.m:g}"
    )
    if pred.theta_err > 0.5:
        features += f", vertex normals smoothed across creases by {pred.theta_err:.2g} deg"
    smooth = mesh.vertex_normals(scene.normals)  # cached: the prediction computed it
    if drawn_as_faces(smooth.positions, smooth.faces):
        features += f", drawn as its faces (every corner its own vertex: {FACES_SHARE:.0%}+ of edges creases)"
    detail = f"(predicted {summary}; {features})"
    for mode in MODES:
        if safety(mode) * pred.rmse[mode] <= budget:
            return mode, f"auto: {mode}, the cheapest mode predicted within RMSE {budget:g} {detail}"
    best: Shading = min(MODES, key=lambda m: pred.rmse[m])
    return best, f"auto: {best}, no mode predicted within RMSE {budget:g}, the least error {detail}"
