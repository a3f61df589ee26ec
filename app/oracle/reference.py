"""The CPU float64 reference: the same equations as the shaders, in numpy. The oracle for tests
and for the accuracy benchmark.

- ``illuminate``: the illumination model of DESIGN.md section 2 at arbitrary points.
- ``rasterize``: the lecture's scanline algorithm, literally: for each scanline ys, the values
  along the two crossed edges are interpolated by y (Ia = I1 - (I1 - I2)(y1 - ys)/(y1 - y2)) and
  along the span by x (Ip = Ib - (Ib - Ia)(xb - xp)/(xb - xa)), with a z-buffer. Vectorised over
  (triangle, scanline) and (span, pixel) pairs. Flat shading fills each span with the face's
  intensity; Gouraud interpolates vertex intensities; Phong interpolates [1/w, P/w, N/w] the same
  way and divides, which is perspective-correct interpolation, then lights every pixel.
- ``analytic_sphere``: the exact ray-sphere hit and normal per pixel (ground truth for spheres).

Pixel centres are at (i + 0.5, j + 0.5) in window coordinates (y up); a pixel belongs to a
triangle when its centre lies on [y_min, y_max) and [x_left, x_right) of the span, as in GL.
Images are returned top row first, like the renderer's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.mesh.load import Mesh, face_normals, vertex_normals
from app.plan.lighting import Lighting, resolve_lighting
from app.plan.view import View, make_view
from app.scene.contract import Scene

TINY2 = 1e-30
TRIANGLE_CHUNK = 200_000  # rasterise this many triangles at a time (bounded memory)


@dataclass
class ReferenceImage:
    rgb: np.ndarray  # (H, W, 3) float64 straight intensities
    alpha: np.ndarray  # (H, W) float64 coverage (0 or 1)
    depth: np.ndarray  # (H, W) window depth, inf where uncovered


def _normalize(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    l2 = np.einsum("ij,ij->i", v, v)
    ok = l2 > TINY2
    out = np.array(np.broadcast_to(fallback, v.shape), dtype=np.float64)
    out[ok] = v[ok] / np.sqrt(l2[ok])[:, None]
    return out


def cos_power(a: np.ndarray, b: np.ndarray, m: float) -> np.ndarray:
    """cos^m of the angle between unit rows of a and b, 0 beyond 90 degrees; cos^0 = 1."""
    d = a - b
    x = 0.5 * np.einsum("ij,ij->i", d, d)
    inside = x < 1.0
    out = np.zeros(len(x))
    if m == 0.0:
        out[inside] = 1.0
    else:
        out[inside] = np.exp(m * np.log1p(-x[inside]))
    return out


def _specular(N, L, V, n_dot_l, model: str, m: float) -> np.ndarray:
    if model == "blinn":
        h = L + V
        h2 = np.einsum("ij,ij->i", h, h)
        out = np.zeros(len(N))
        ok = h2 > 1e-12
        out[ok] = cos_power(N[ok], h[ok] / np.sqrt(h2[ok])[:, None], m)
        return out
    R = 2.0 * n_dot_l[:, None] * N - L
    return cos_power(R, V, m)


def illuminate(lighting: Lighting, P: np.ndarray, N: np.ndarray, scene: Scene) -> np.ndarray:
    """Intensity (n, 3) at points P (n, 3) with unit normals N (n, 3), normalised space."""
    has_specular = scene.material.ks > 0.0 and max(scene.material.specular_color) > 0.0
    if scene.viewer == "local":
        V = _normalize(lighting.eye[None, :] - P, N)
    else:
        V = np.broadcast_to(lighting.view_dir, P.shape)
    I = np.tile(lighting.ambient_term, (len(P), 1))

    def add(L: np.ndarray, color: np.ndarray, f_att: np.ndarray | float) -> None:
        n_dot_l = np.einsum("ij,ij->i", N, L)
        lit = n_dot_l > 0.0
        term = lighting.diffuse_color[None, :] * n_dot_l[:, None]
        if has_specular:
            spec = _specular(N, L, V, n_dot_l, scene.specular_model, lighting.m)
            term = term + lighting.specular_color[None, :] * spec[:, None]
        contribution = np.where(lit[:, None], term, 0.0) * color[None, :]
        I[...] += contribution * (f_att[:, None] if isinstance(f_att, np.ndarray) else f_att)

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
    return I


def depth_cue(lighting: Lighting, I: np.ndarray, eye_depth: np.ndarray) -> np.ndarray:
    if lighting.cue_color is None:
        return I
    front, back = lighting.cue_depth
    t = np.clip((back - eye_depth) / (back - front), 0.0, 1.0)
    s = (lighting.cue_s[1] + (lighting.cue_s[0] - lighting.cue_s[1]) * t)[:, None]
    return s * I + (1.0 - s) * lighting.cue_color[None, :]


# -- the scanline rasteriser ------------------------------------------------------------------


def _to_window(view: View, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Window coordinates (x, y, z_window) and clip w for points P (n, 3)."""
    clip = np.c_[P, np.ones(len(P))] @ view.mvp.T
    w = clip[:, 3]
    ndc = clip[:, :3] / w[:, None]
    win = np.c_[
        (ndc[:, 0] + 1) * 0.5 * view.width, (ndc[:, 1] + 1) * 0.5 * view.height, (ndc[:, 2] + 1) * 0.5
    ]
    return win, w


def _lerp(a: np.ndarray, b: np.ndarray, num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """The lecture's edge/span form: a - (a - b) * num / den, broadcasting attributes."""
    return a - (a - b) * (num / den)[:, None]


def rasterize(win: np.ndarray, attrs: np.ndarray, width: int, height: int):
    """Scanline-rasterise triangles. win: (F, 3, 3) window coords per corner; attrs: (F, 3, k).

    Returns (tri, pixel index y*width + x, window z, interpolated attributes) for every
    covered (triangle, pixel) fragment, before the depth test.
    """
    order = np.argsort(win[:, :, 1], axis=1, kind="stable")
    win = np.take_along_axis(win, order[:, :, None], axis=1)
    attrs = np.take_along_axis(attrs, order[:, :, None], axis=1)
    y0, y2 = win[:, 0, 1], win[:, 2, 1]
    first = np.clip(np.ceil(y0 - 0.5), 0, height).astype(np.int64)
    last = np.clip(np.ceil(y2 - 0.5), 0, height).astype(np.int64)  # exclusive
    rows = np.maximum(last - first, 0)
    rows[y2 <= y0] = 0
    tri = np.repeat(np.arange(len(win)), rows)
    if tri.size == 0:
        return (np.zeros(0, np.int64),) * 2 + (np.zeros(0), np.zeros((0, attrs.shape[2])))
    row = np.arange(tri.size) - np.repeat(np.cumsum(rows) - rows, rows) + first[tri]
    ys = row + 0.5
    v = win[tri]
    a = attrs[tri]
    # edge 1-3 (the long edge) and the short edge crossed at ys
    xa = _lerp(v[:, 0, :1], v[:, 2, :1], v[:, 0, 1] - ys, v[:, 0, 1] - v[:, 2, 1])[:, 0]
    Ia = _lerp(
        np.c_[v[:, 0, 2:3], a[:, 0]], np.c_[v[:, 2, 2:3], a[:, 2]], v[:, 0, 1] - ys, v[:, 0, 1] - v[:, 2, 1]
    )
    upper = ys >= v[:, 1, 1]
    s0 = np.where(upper, 1, 0)
    s1 = np.where(upper, 2, 1)
    idx = np.arange(tri.size)
    ys0, ys1 = v[idx, s0, 1], v[idx, s1, 1]
    xb = _lerp(v[idx, s0, :1], v[idx, s1, :1], ys0 - ys, ys0 - ys1)[:, 0]
    Ib = _lerp(np.c_[v[idx, s0, 2:3], a[idx, s0]], np.c_[v[idx, s1, 2:3], a[idx, s1]], ys0 - ys, ys0 - ys1)
    left, right = np.minimum(xa, xb), np.maximum(xa, xb)
    x_first = np.clip(np.ceil(left - 0.5), 0, width).astype(np.int64)
    x_last = np.clip(np.ceil(right - 0.5), 0, width).astype(np.int64)
    count = np.maximum(x_last - x_first, 0)
    span = np.repeat(np.arange(tri.size), count)
    xp = np.arange(span.size) - np.repeat(np.cumsum(count) - count, count) + x_first[span] + 0.5
    Ip = _lerp(Ib[span], Ia[span], xb[span] - xp, xb[span] - xa[span])
    pixel = row[span] * width + (xp - 0.5).astype(np.int64)
    return tri[span], pixel, Ip[:, 0], Ip[:, 1:]


def _resolve_depth(tri, pixel, z, values, width, height, k):
    """Keep the nearest fragment per pixel (GL_LESS, earliest triangle wins ties)."""
    order = np.lexsort((tri, z, pixel))
    pixel, z, values, tri = pixel[order], z[order], values[order], tri[order]
    keep = np.r_[True, pixel[1:] != pixel[:-1]]
    image = np.zeros((height * width, k))
    depth = np.full(height * width, np.inf)
    winner = np.full(height * width, -1)
    image[pixel[keep]] = values[keep]
    depth[pixel[keep]] = z[keep]
    winner[pixel[keep]] = tri[keep]
    return image, depth, winner


def _rasterize_chunks(win: np.ndarray, attrs: np.ndarray, width: int, height: int):
    """Rasterise and depth-resolve in chunks of triangles; earlier triangles win depth ties."""
    k = attrs.shape[2] + 1
    image, depth, winner = (
        np.zeros((height * width, k - 1)),
        np.full(height * width, np.inf),
        np.full(height * width, -1),
    )
    for start in range(0, len(win), TRIANGLE_CHUNK):
        stop = start + TRIANGLE_CHUNK
        tri, pixel, z, values = rasterize(win[start:stop], attrs[start:stop], width, height)
        part, part_depth, part_winner = _resolve_depth(tri, pixel, z, values, width, height, k - 1)
        closer = part_depth < depth
        image[closer], depth[closer], winner[closer] = (
            part[closer],
            part_depth[closer],
            part_winner[closer] + start,
        )
    return image, depth, winner


def render_reference(scene: Scene, mesh: Mesh, shading: str | None = None) -> ReferenceImage:
    """The float64 image of ``mesh`` under ``scene`` (no anti-aliasing; samples are ignored)."""
    mode = shading or ("phong" if scene.shading == "auto" else scene.shading)
    out = scene.output
    width, height = out.width, out.height
    view = make_view(scene.camera, width, height, mesh.to_normalized)
    lighting = resolve_lighting(scene, view, mesh.center, mesh.radius)
    if mode == "flat":
        positions, faces = mesh.vertices, mesh.faces
        fn, _ = face_normals(positions, faces)
    else:
        positions, normals, faces = vertex_normals(
            mesh,
            weighting=scene.normals.weighting,
            crease_angle=scene.normals.crease_angle,
            recompute=scene.normals.recompute,
        )
        fn, _ = face_normals(positions, faces)
    win_v, w_v = _to_window(view, positions)
    win = win_v[faces]
    e1, e2 = win[:, 1, :2] - win[:, 0, :2], win[:, 2, :2] - win[:, 0, :2]
    front = (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) > 0  # counter-clockwise on screen
    sign = np.where(front, 1.0, -1.0)[:, None]
    eye_depth_v = (
        w_v if not view.orthographic else -(np.c_[positions, np.ones(len(positions))] @ view.view.T)[:, 2]
    )
    if mode == "flat":
        centroids = positions[faces].mean(axis=1)
        colors = illuminate(lighting, centroids, fn * sign, scene)
        attrs = np.repeat(colors[:, None, :], 3, axis=1)
    elif mode == "gouraud":
        front_colors = illuminate(lighting, positions, normals, scene)
        back_colors = illuminate(lighting, positions, -normals, scene)
        attrs = np.where(front[:, None, None], front_colors[faces], back_colors[faces])
    else:
        inv_w = 1.0 / w_v
        per_vertex = np.c_[inv_w, positions * inv_w[:, None], normals * inv_w[:, None], eye_depth_v * inv_w]
        attrs = per_vertex[faces]
    if lighting.cue_color is not None and mode != "phong":
        inv_w = 1.0 / w_v
        attrs = np.concatenate([attrs, np.c_[inv_w, eye_depth_v * inv_w][faces]], axis=2)
    image, depth, winner = _rasterize_chunks(win, attrs, width, height)
    covered = winner >= 0
    frag = image[covered]
    if mode == "phong":
        inv_w = frag[:, 0:1]
        P = frag[:, 1:4] / inv_w
        n_raw = frag[:, 4:7] / inv_w
        flip = sign[winner[covered]]
        toward_viewer = fn[winner[covered]] * flip
        N = _normalize(n_raw, np.zeros(3))
        degenerate = np.einsum("ij,ij->i", n_raw, n_raw) <= TINY2
        N = np.where(degenerate[:, None], toward_viewer, N * flip)
        I = illuminate(lighting, P, N, scene)
        eye_depth = frag[:, 7] / frag[:, 0]
    else:
        I = frag[:, :3]
        eye_depth = frag[:, 4] / frag[:, 3] if lighting.cue_color is not None else None
    if lighting.cue_color is not None:
        I = depth_cue(lighting, I, eye_depth)
    rgb = np.zeros((height * width, 3))
    rgb[covered] = I
    return ReferenceImage(
        rgb.reshape(height, width, 3)[::-1],
        covered.astype(np.float64).reshape(height, width)[::-1],
        depth.reshape(height, width)[::-1],
    )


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
    I = illuminate(lighting, P, N, scene)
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
