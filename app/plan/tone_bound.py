"""Tone ``fit``'s bound on the intensity (issue 20 item 9): the most the model can give at any unit
normal, not the sum of every light at normal incidence, which no normal sees at once.

For the directional lights under an infinite viewer, L and V are constant, so a part's
``Kd·Od·Σ Ip max(N·L, 0) + Ks·Os·Σ Ip spec`` is a function of the normal N alone. Its maximum over
the sphere is bounded on a grid of directions G with covering radius δ (every unit vector lies
within δ of a grid point): for N within δ of G, angle(N, L) ≥ angle(G, L) − δ, angle(N, H) ≥
angle(G, H) − δ (Blinn), and angle(R(N), V) ≥ angle(R(G), V) − 2δ (Phong: R(N) is L turned half a
turn about N, and two half-turns about axes α apart compose to a rotation by 2α). Each term is a
non-increasing function of its angle, so evaluating it at the shifted angles over the grid bounds
it from above everywhere: a bound, not an estimate, tight to about δ (2.5°; a new light set costs
about 8 ms of CPU for eight lights; 48 cells a side, 1.7°, would be 3 % brighter at 2× the cost).
The specular peaks of lights whose half-vectors lie apart are then not summed.

A local viewer's V, seen from any point of the mesh's bounding sphere, lies within asin(1/|eye|)
of the direction to the centre: the angles are shifted by that cone as well (``_lobe_cosines``).
Point lights (their L varies per point) keep the plain bound, f_att·Ip·(Kd·Od + Ks·Os) at their
least attenuation.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

FACE_CELLS = 32  # grid cells along a cube face's side (6 · 32² = 6,144 directions, δ = 2.5°)
DIRECT_PARTS = 32  # more parts than this: the grid's Pareto front only
MAX_EXPONENT_LEVELS = 8  # parts' exponents are grouped into at most this many levels (rounded down)


def _lift(axis: int, sign: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Points (a, b) of the cube face ``sign``·e_axis projected onto the unit sphere."""
    p = np.empty(a.shape + (3,))
    p[..., axis], p[..., (axis + 1) % 3], p[..., (axis + 2) % 3] = sign, a, b
    return p / np.linalg.norm(p, axis=-1, keepdims=True)


@lru_cache(maxsize=1)
def sphere_grid() -> tuple[np.ndarray, float]:
    """(n, 3) unit directions, the centres of a gnomonic cube-sphere grid, and its covering radius δ
    in radians: each cell is a geodesic quadrilateral (its edges are great-circle arcs), so the
    cap of radius (largest centre-to-corner angle) about its centre holds it."""
    edges = np.linspace(-1.0, 1.0, FACE_CELLS + 1)
    mids = 0.5 * (edges[:-1] + edges[1:])
    a, b = np.meshgrid(mids, mids, indexing="ij")
    centres = _lift(0, 1.0, a, b)
    cos_min = 1.0
    for da, db in ((0, 0), (0, 1), (1, 0), (1, 1)):
        ca, cb = np.meshgrid(edges[da:FACE_CELLS + da], edges[db:FACE_CELLS + db], indexing="ij")
        cos_min = min(cos_min, float((centres * _lift(0, 1.0, ca, cb)).sum(axis=-1).min()))
    directions = np.concatenate([_lift(axis, sign, a, b).reshape(-1, 3)
                                 for axis in range(3) for sign in (-1.0, 1.0)])
    return directions, float(np.arccos(cos_min)) + 1e-9


def _shifted_cos(cosines: np.ndarray, shift: float) -> np.ndarray:
    """cos(max(angle − shift, 0)), 0 from 90° on: the most the cosine can be within ``shift``
    (cos(θ − s) = cos θ cos s + sin θ sin s, without an arccos)."""
    if shift >= np.pi:
        return np.ones_like(cosines)
    c = np.clip(cosines, -1.0, 1.0)
    turned = c * np.cos(shift) + np.sqrt(1.0 - c * c) * np.sin(shift)
    return np.where(c >= np.cos(shift), 1.0, np.maximum(turned, 0.0))


def _lobe_cosines(grid: np.ndarray, delta: float, light: np.ndarray, view: np.ndarray, cone: float,
                  model: str) -> np.ndarray:
    """(n,) the largest cosine the specular term can take within δ of each grid direction, for V
    within ``cone`` radians of ``view`` (0: an infinite viewer). Phong: angle(R, V) moves by at most
    2δ + cone. Blinn: H = (L + V)/|L + V| moves by at most cone / |L + V| (its derivative in V is
    at most 1/|L + V|), where |L + V| ≥ 2 cos((angle(L, view) + cone)/2) over the cone; where the
    cone reaches −L there is no bound but 1."""
    if model == "phong":
        reflected = 2.0 * (grid @ light)[:, None] * grid - light
        return _shifted_cos(reflected @ view, 2.0 * delta + cone)
    widest = float(np.arccos(np.clip(light @ view, -1.0, 1.0))) + cone
    if widest >= np.pi - 1e-6:
        return np.ones(len(grid))
    half = (light + view) / np.linalg.norm(light + view)
    return _shifted_cos(grid @ half, delta + cone / (2.0 * np.cos(0.5 * widest)))


def exponent_levels(m: np.ndarray) -> np.ndarray:
    """(P,) each part's exponent rounded down to one of at most ``MAX_EXPONENT_LEVELS`` values
    (a smaller m is a wider lobe: bounding with it is safe)."""
    if len(np.unique(m)) <= MAX_EXPONENT_LEVELS:
        return m
    ladder = np.concatenate([[0.0], 2.0 ** np.arange(MAX_EXPONENT_LEVELS - 1)])
    return ladder[np.searchsorted(ladder, m, side="right") - 1]


def _pareto(first: np.ndarray, second: np.ndarray) -> np.ndarray:
    """Indices of the points not dominated in both coordinates (the only ones a maximum of
    a·first + b·second with a, b ≥ 0 can pick)."""
    order = np.lexsort((-second, -first))
    best = np.maximum.accumulate(np.concatenate([[-np.inf], second[order][:-1]]))
    return order[second[order] > best]


def _channel_peaks(diffuse_sum: np.ndarray, lobes: np.ndarray, diffuse: np.ndarray,
                   specular: np.ndarray) -> np.ndarray:
    """(P, 3) max over grid directions of diffuse·diffuse_sum + specular·lobes, per channel (over
    the Pareto front of the grid where there are many parts)."""
    out = np.zeros_like(diffuse)
    for channel in range(3):
        keep = (_pareto(diffuse_sum[:, channel], lobes[:, channel]) if len(diffuse) > DIRECT_PARTS
                else slice(None))
        values = (diffuse[:, channel, None] * diffuse_sum[keep, channel]
                  + specular[:, channel, None] * lobes[keep, channel])
        out[:, channel] = values.max(axis=1)
    return out


@lru_cache(maxsize=64)
def _grid_sums(lights: tuple[tuple[float, ...], ...], view: tuple[float, float, float], cone: float,
               model: str, level: float) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) each grid direction's bound on Σ Ip max(N·L, 0) and on Σ Ip spec^level (``lights``:
    rows of direction and colour; cached: a batch renders many meshes under one preset)."""
    grid, delta = sphere_grid()
    rows = np.asarray(lights, dtype=np.float64).reshape(-1, 6)
    directions, colors = rows[:, :3], rows[:, 3:]
    diffuse_sum = _shifted_cos(grid @ directions.T, delta) @ colors
    lobes = np.zeros_like(diffuse_sum)
    for light, color in zip(directions, colors, strict=True):
        lobes += (_lobe_cosines(grid, delta, light, np.asarray(view), cone, model) ** level)[:, None] * color
    return diffuse_sum, lobes


def directional_peak(directions: np.ndarray, colors: np.ndarray, view: np.ndarray, cone: float,
                     model: str, diffuse: np.ndarray, specular: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(P, 3) the most ``diffuse·Σ Ip max(N·L, 0) + specular·Σ Ip spec`` reaches over unit normals
    N, per part and channel, for V within ``cone`` radians of ``view`` (0: an infinite viewer)."""
    lights = tuple(tuple(row) for row in np.hstack([directions, colors]).tolist())
    levels = exponent_levels(m)
    out = np.zeros_like(diffuse)
    for level in np.unique(levels):
        rows = levels == level
        diffuse_sum, lobes = _grid_sums(lights, (float(view[0]), float(view[1]), float(view[2])),
                                        float(cone), model, float(level))
        out[rows] = _channel_peaks(diffuse_sum, lobes, diffuse[rows], specular[rows])
    return out
