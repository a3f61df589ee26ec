"""The CPU float64 reference image of a ``FramePlan``: the same equations as the shaders
(app/oracle/illumination.py) rasterised by the lecture's scanline algorithm (app/oracle/raster.py).
The oracle for tests and for the accuracy benchmark.

Flat shading fills each span with the face's intensity (evaluated at its centroid); Gouraud
interpolates vertex intensities; Phong interpolates [1/w, P/w, N/w] the same way and divides,
which is perspective-correct interpolation, then lights every pixel. Images are returned top row
first, like the renderer's; there is no anti-aliasing (the plan's samples are ignored).

Textured (DESIGN.md §3): flat and Gouraud carry the coefficient of the texel and the specular
colour apart (per face, or per corner and interpolated by the lecture's scanline form), texture
coordinates are interpolated perspective-correctly ([uv/w, 1/w]) in every mode, and a pixel is
texel(uv) · coefficient + specular (app/oracle/texturing.py samples the texel).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.mesh import Mesh
from app.oracle.illumination import TINY2, Surfaces, _normalize, depth_cue, illuminate_split
from app.oracle.raster import rasterize_chunks, to_window
from app.oracle.texturing import drawn, texel_colors
from app.plan import FramePlan, Shading, build_plan
from app.plan.vertex_data import corner_tints
from app.scene import Scene


@dataclass
class ReferenceImage:
    rgb: np.ndarray  # (H, W, 3) float64 straight intensities
    alpha: np.ndarray  # (H, W) float64 coverage (0 or 1)
    depth: np.ndarray  # (H, W) window depth, inf where uncovered


def render_reference(scene: Scene, mesh: Mesh, shading: Shading | None = None) -> ReferenceImage:
    """The float64 image of ``mesh`` under ``scene`` (its plan built here; ``shading`` forces a
    mode, as ``GLRenderer.render`` does)."""
    return reference_image(build_plan(scene, mesh, shading=shading, readback="float"), mesh)


def _corner_surfaces(plan: FramePlan) -> Surfaces | None:
    """The material of every triangle corner, rows face by face (F * 3), or None."""
    table = plan.lighting.surfaces
    if table is None:
        return None
    ambient, diffuse, specular, m = table.corner_surfaces()
    return Surfaces(ambient.reshape(-1, 3), diffuse.reshape(-1, 3), specular.reshape(-1, 3), m.reshape(-1),
                    table.corner_emissions().reshape(-1, 3))


def _face_surfaces(corners: Surfaces, faces: int) -> Surfaces:
    """Flat shading's material per face: the part's, with the corner colours' mean (at the centroid)."""
    mean = lambda a: a.reshape(faces, 3, -1).mean(axis=1)  # noqa: E731
    return Surfaces(mean(corners.ambient), mean(corners.diffuse), mean(corners.specular), corners.m[::3],
                    mean(corners.emission))


def _vertex_attributes(plan: FramePlan, mesh: Mesh, front: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """(F, 3, k) attributes per triangle corner to interpolate: intensities (flat, Gouraud) or
    [1/w, P/w, N/w, depth/w (, tint/w)] (Phong), with [1/w, depth/w] appended for the depth cue."""
    lighting, view, mode = plan.lighting, plan.view, plan.shading
    fn, _ = mesh.face_normals
    corners = _corner_surfaces(plan)
    if mode == "flat":
        positions, faces, normals = mesh.vertices, mesh.faces, mesh.vertices  # normals unused when flat
    else:
        assert plan.vertex_data.normals is not None
        smooth = mesh.vertex_normals(plan.vertex_data.normals)
        positions, faces, normals = smooth.positions, smooth.faces, smooth.normals
    _, w_v = to_window(view, positions)
    eye_depth_v = (
        w_v if not view.orthographic else -(np.c_[positions, np.ones(len(positions))] @ view.view.T)[:, 2]
    )
    textured = _textured(plan)
    lit = lambda P, N, s: _lit_colors(plan, P, N, s, textured)  # noqa: E731
    if mode == "flat":
        surfaces = None if corners is None else _face_surfaces(corners, len(faces))
        colors = lit(positions[faces].mean(axis=1), fn * sign, surfaces)
        attrs = np.repeat(colors[:, None, :], 3, axis=1)
    elif mode == "gouraud":  # corner by corner: a vertex may belong to several parts
        P, Nc = positions[faces].reshape(-1, 3), normals[faces].reshape(-1, 3)
        front_colors = lit(P, Nc, corners).reshape(len(faces), 3, -1)
        back_colors = lit(P, -Nc, corners).reshape(len(faces), 3, -1)
        attrs = np.where(front[:, None, None], front_colors, back_colors)
    else:
        inv_w = 1.0 / w_v
        per_vertex = np.c_[inv_w, positions * inv_w[:, None], normals * inv_w[:, None], eye_depth_v * inv_w]
        attrs = per_vertex[faces]
        if corners is not None:  # the tint, interpolated perspective-correctly as the shader's
            tint = corner_tints(mesh, plan.vertex_data.tinted)
            attrs = np.concatenate([attrs, tint * inv_w[faces][:, :, None]], axis=2)
    if textured:  # [uv/w (, 1/w)]: perspective-correct in every mode
        assert plan.lighting.surfaces is not None and plan.lighting.surfaces.corner_uvs is not None
        inv_w = (1.0 / w_v)[faces][:, :, None]
        uv = plan.lighting.surfaces.corner_uvs.astype(np.float64) * inv_w
        attrs = np.concatenate([attrs, uv] if mode == "phong" else [attrs, uv, inv_w], axis=2)
    if lighting.cue_color is not None and mode != "phong":
        inv_w = 1.0 / w_v
        attrs = np.concatenate([attrs, np.c_[inv_w, eye_depth_v * inv_w][faces]], axis=2)
    return attrs


def _textured(plan: FramePlan) -> bool:
    return plan.lighting.surfaces is not None and plan.lighting.surfaces.textured


def _uv(plan: FramePlan, frag: np.ndarray) -> np.ndarray:
    """Textured: the texture coordinates of fragments from their interpolated [uv/w, 1/w]."""
    if plan.shading == "phong":  # [1/w, P/w, N/w, depth/w, tint/w, uv/w]
        return frag[:, 11:13] / frag[:, 0:1]
    return frag[:, 6:8] / frag[:, 8:9]  # [coefficient, specular, uv/w, 1/w]


def _lit_colors(plan: FramePlan, P: np.ndarray, N: np.ndarray, surfaces: Surfaces | None,
                textured: bool) -> np.ndarray:
    """(n, 3) I, or textured (n, 6) the coefficient of the texel and the specular colour."""
    coefficient, highlight = illuminate_split(plan.lighting, P, N, surfaces)
    return np.c_[coefficient, highlight] if textured else coefficient + highlight


def _pixel_surfaces(plan: FramePlan, frag: np.ndarray, winner: np.ndarray) -> Surfaces | None:
    """Phong: each covered pixel's material from its triangle's part and the interpolated tint."""
    table = plan.lighting.surfaces
    if table is None:
        return None
    part = table.face_parts[winner]
    tint = frag[:, 8:11] / frag[:, 0:1]
    return Surfaces(
        table.ambient[part] * tint,
        table.diffuse[part] * tint,
        table.specular[part],
        table.m[part],
        table.emissions()[part],
    )


def _shade_fragments(
    plan: FramePlan, mesh: Mesh, frag: np.ndarray, winner: np.ndarray, sign: np.ndarray
) -> np.ndarray:
    """Intensities of the covered pixels from their interpolated attributes."""
    lighting, textured = plan.lighting, _textured(plan)
    if plan.shading == "phong":
        fn, _ = mesh.face_normals
        inv_w = frag[:, 0:1]
        P = frag[:, 1:4] / inv_w
        n_raw = frag[:, 4:7] / inv_w
        flip = sign[winner]
        toward_viewer = fn[winner] * flip
        N = _normalize(n_raw, np.zeros(3))
        degenerate = np.einsum("ij,ij->i", n_raw, n_raw) <= TINY2
        N = np.where(degenerate[:, None], toward_viewer, N * flip)
        coefficient, highlight = illuminate_split(lighting, P, N, _pixel_surfaces(plan, frag, winner))
        eye_depth = frag[:, 7] / frag[:, 0]
    else:
        base = 9 if textured else 3  # [I] or [coefficient, specular, uv/w, 1/w]
        coefficient = frag[:, :3]
        highlight = frag[:, 3:6] if textured else np.zeros_like(coefficient)
        eye_depth = frag[:, base + 1] / frag[:, base] if lighting.cue_color is not None else None
    if textured:
        assert lighting.surfaces is not None
        coefficient = texel_colors(lighting.surfaces, winner, _uv(plan, frag)) * coefficient
    I = coefficient + highlight
    if lighting.cue_color is not None:
        I = depth_cue(lighting, I, eye_depth)
    return I


def reference_image(plan: FramePlan, mesh: Mesh) -> ReferenceImage:
    """The float64 image of ``mesh`` drawn as ``plan`` says."""
    width, height = plan.output.width, plan.output.height
    # the winding on screen: positions of split vertices equal the mesh's, so the mesh's own do
    win = to_window(plan.view, mesh.vertices)[0][mesh.faces]
    e1, e2 = win[:, 1, :2] - win[:, 0, :2], win[:, 2, :2] - win[:, 0, :2]
    front = (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) > 0  # counter-clockwise on screen
    sign = np.where(front, 1.0, -1.0)[:, None]
    attrs = _vertex_attributes(plan, mesh, front, sign)
    table = plan.lighting.surfaces
    keep = None
    if table is not None and table.alpha_mask:  # alphaMode MASK: a discard before the depth test
        keep = lambda tri, values: drawn(table, tri, _uv(plan, values))  # noqa: E731
    if plan.lighting.table.cull_back:  # back faces are not drawn (glTF doubleSided false)
        masked = keep
        keep = lambda tri, values: front[tri] & (True if masked is None else masked(tri, values))  # noqa: E731
    image, depth, winner = rasterize_chunks(win, attrs, width, height, keep)
    covered = winner >= 0
    I = _shade_fragments(plan, mesh, image[covered], winner[covered], sign)
    rgb = np.zeros((height * width, 3))
    rgb[covered] = I
    return ReferenceImage(
        rgb.reshape(height, width, 3)[::-1],
        covered.astype(np.float64).reshape(height, width)[::-1],
        depth.reshape(height, width)[::-1],
    )
