"""The illumination model of DESIGN.md section 2 in float64 numpy, at arbitrary points: the
oracle's equations, evaluated on the same resolved ``Lighting`` as the shaders."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.plan import Lighting

TINY2 = 1e-30


@dataclass(frozen=True)
class Surfaces:
    """The material per point (n rows), for meshes with per-part materials."""

    ambient: np.ndarray  # (n, 3) Ia * Ka * Od
    diffuse: np.ndarray  # (n, 3) Kd * Od
    specular: np.ndarray  # (n, 3) Ks * Os
    m: np.ndarray  # (n,)
    emission: np.ndarray | float = 0.0  # (n, 3) E, added unlit


def _normalize(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    l2 = np.einsum("ij,ij->i", v, v)
    ok = l2 > TINY2
    out = np.array(np.broadcast_to(fallback, v.shape), dtype=np.float64)
    out[ok] = v[ok] / np.sqrt(l2[ok])[:, None]
    return out


def cos_power(a: np.ndarray, b: np.ndarray, m: float | np.ndarray) -> np.ndarray:
    """cos^m of the angle between unit rows of a and b, 0 beyond 90 degrees; cos^0 = 1. ``m``: one
    exponent, or one per row."""
    d = a - b
    x = 0.5 * np.einsum("ij,ij->i", d, d)
    inside = x < 1.0
    out = np.zeros(len(x))
    if np.ndim(m) == 0 and m == 0.0:
        out[inside] = 1.0
    else:
        exponent = m if np.ndim(m) == 0 else np.asarray(m)[inside]
        out[inside] = np.exp(exponent * np.log1p(-x[inside]))  # m = 0 rows: exp(0) = 1
    return out


def _specular(N, L, V, n_dot_l, model: str, m: float | np.ndarray) -> np.ndarray:
    if model == "blinn":
        h = L + V
        h2 = np.einsum("ij,ij->i", h, h)
        out = np.zeros(len(N))
        ok = h2 > 1e-12
        exponent = m[ok] if isinstance(m, np.ndarray) else m
        out[ok] = cos_power(N[ok], h[ok] / np.sqrt(h2[ok])[:, None], exponent)
        return out
    R = 2.0 * n_dot_l[:, None] * N - L
    return cos_power(R, V, m)


def illuminate_split(
    lighting: Lighting, P: np.ndarray, N: np.ndarray, surfaces: Surfaces | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The model's two sums (n, 3) at points P (n, 3) with unit normals N (n, 3), normalised space:
    the coefficient that a texel of Od multiplies, Ia·Ka·Od + Σ f_att·Ip·Kd·Od·max(N·L, 0), and the
    specular colour Σ f_att·Ip·Ks·Os·spec (DESIGN.md §3) plus the emission E; the material of
    ``lighting``, or per point from ``surfaces``."""
    if lighting.viewer_local:
        V = _normalize(lighting.eye[None, :] - P, N)
    else:
        V = np.broadcast_to(lighting.view_dir, P.shape)
    m: float | np.ndarray
    if surfaces is None:
        ambient, diffuse = lighting.ambient_term[None, :], lighting.diffuse_color[None, :]
        specular, m = lighting.specular_color[None, :], lighting.m
    else:
        ambient, diffuse, specular, m = surfaces.ambient, surfaces.diffuse, surfaces.specular, surfaces.m
    coefficient = np.array(np.broadcast_to(ambient, P.shape), dtype=np.float64)
    highlight = np.zeros(P.shape) + (0.0 if surfaces is None else surfaces.emission)  # E: unlit

    def add(L: np.ndarray, color: np.ndarray, f_att: np.ndarray | float) -> None:
        n_dot_l = np.einsum("ij,ij->i", N, L)
        lit = (n_dot_l > 0.0)[:, None]
        scale = color[None, :] * (f_att[:, None] if isinstance(f_att, np.ndarray) else f_att)
        coefficient[...] += np.where(lit, diffuse * n_dot_l[:, None], 0.0) * scale
        if lighting.specular:
            spec = _specular(N, L, V, n_dot_l, lighting.specular_model, m)
            highlight[...] += np.where(lit, specular * spec[:, None], 0.0) * scale

    for direction, color in zip(lighting.directions, lighting.directional_colors, strict=True):
        add(np.broadcast_to(direction, P.shape), color, 1.0)
    for position, color, c in zip(
        lighting.positions, lighting.point_colors, lighting.attenuations, strict=True
    ):
        to_light = position[None, :] - P
        d = np.sqrt(np.einsum("ij,ij->i", to_light, to_light)) * lighting.distance_scale
        denom = c[0] + d * (c[1] + d * c[2])
        with np.errstate(divide="ignore", over="ignore"):
            f_att = np.where(denom <= 1.0, 1.0, 1.0 / np.maximum(denom, 1.0))
        add(_normalize(to_light, N), color, f_att)
    return coefficient, highlight


def illuminate(
    lighting: Lighting, P: np.ndarray, N: np.ndarray, surfaces: Surfaces | None = None
) -> np.ndarray:
    """Intensity (n, 3) at points P (n, 3) with unit normals N (n, 3): the two sums added."""
    coefficient, highlight = illuminate_split(lighting, P, N, surfaces)
    return coefficient + highlight


def depth_cue(lighting: Lighting, I: np.ndarray, eye_depth: np.ndarray) -> np.ndarray:
    if lighting.cue_color is None:
        return I
    front, back = lighting.cue_depth
    t = np.clip((back - eye_depth) / (back - front), 0.0, 1.0)
    s = (lighting.cue_s[1] + (lighting.cue_s[0] - lighting.cue_s[1]) * t)[:, None]
    return s * I + (1.0 - s) * lighting.cue_color[None, :]
