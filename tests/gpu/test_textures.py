"""Base-colour textures (DESIGN.md §2/§3, issue 20): Od = factor × texel(uv) × vertex colour in
flat, Gouraud and Phong against the float64 oracle (2/255 on 99.5 % of covered pixels), the texel
decoded from sRGB before it is filtered, upright pictures from glTF and OBJ, the specular term never
textured, the Gouraud split, texCoord 1, KHR_texture_transform and the three wrap modes. The
files are built here (tests/textured_files.py). Run on EGL and on OSMesa (FACET_GL_BACKEND)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from app.mesh import FileMaterial, Mesh, load_mesh, mesh_from_arrays
from app.mesh.colors import srgb_to_linear
from app.mesh.texture import LINEAR, NEAREST, Sampler, Texture, open_texture
from app.oracle import reference_image
from app.plan import build_plan
from app.plan.variants import assemble
from app.scene import DirectionalLight, Output, PointLight, Scene
from tests.imagecheck import compare_float
from tests.textured_files import CORNERS, QUAD_UV, image_bytes, quad_glb, quad_gltf_with_uri, quad_obj

MODES = ["flat", "gouraud", "phong"]
FILTERS = {"nearest": NEAREST, "linear": LINEAR}
HEAD_ON = {"azimuth": 0.0, "elevation": 0.0, "zoom": 1.3}
LEVEL = 1 / 255


def ambient_scene(size: int = 96, camera: dict | None = None) -> Scene:
    """Ambient light only, Ia·Ka = 1: every pixel is its texel's linear value."""
    return Scene(output=Output(width=size, height=size, samples=1), lights=[], ambient=(1.0, 1.0, 1.0),
                 material={"ka": 1.0}, camera=camera or HEAD_ON)


def sampler_dict(filter_name: str, wrap: int = 33071) -> dict:
    gl = FILTERS[filter_name]
    return {"magFilter": gl, "minFilter": gl, "wrapS": wrap, "wrapT": wrap}


def both(renderer, scene: Scene, mesh: Mesh, mode: str):
    plan = build_plan(scene, mesh, shading=mode, readback="float")
    return plan, renderer.frame(plan, mesh), reference_image(plan, mesh)


def check(renderer, name: str, scene: Scene, mesh: Mesh, mode: str):
    plan, frame, ref = both(renderer, scene, mesh, mode)
    assert plan.variant.textured and "+tex+" in plan.label
    compare_float(name, frame.rgb, frame.alpha, ref.rgb, ref.alpha)
    return frame


def grid(n: int = 12, uv_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An n×n-cell grid over [-1, 1]² at z = 0 (vertices, faces, per-corner glTF uv)."""
    t = np.linspace(-1.0, 1.0, n + 1)
    x, y = np.meshgrid(t, t)
    vertices = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    uv = np.c_[(x.ravel() + 1) / 2, (1 - y.ravel()) / 2] * uv_scale
    i = np.arange(n)[None, :] + (n + 1) * np.arange(n)[:, None]
    a, b, c, d = i.ravel(), i.ravel() + 1, i.ravel() + n + 2, i.ravel() + n + 1
    faces = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return vertices, faces, uv[faces]


def textured_grid(texture: Texture, n: int = 12, uv_scale: float = 1.0, **material) -> Mesh:
    vertices, faces, uvs = grid(n, uv_scale)
    part = FileMaterial("tex", diffuse_color=(1.0, 1.0, 1.0), **material)
    return mesh_from_arrays(vertices, faces, name="grid", parts=(part,), face_parts=np.zeros(len(faces)),
                            corner_uvs=uvs, textures=(texture,))


def texture_of(rgb: np.ndarray, sampler: Sampler | None = None) -> Texture:
    opened = open_texture(image_bytes(rgb), "test.png", sampler or Sampler())
    assert isinstance(opened, Texture)
    return opened


@pytest.mark.parametrize("filter_name", FILTERS)
@pytest.mark.parametrize("mode", MODES)
def test_a_magnified_quad_matches_the_oracle(renderer, mode: str, filter_name: str) -> None:
    mesh = load_mesh(quad_glb(image_bytes(CORNERS), sampler=sampler_dict(filter_name)), "glb")
    frame = check(renderer, f"tex-quad-{mode}-{filter_name}", ambient_scene(), mesh, mode)
    assert frame.alpha.mean() > 0.5  # magnified: 4 texels over ~70 pixels a side


def test_texels_are_decoded_from_srgb_before_they_are_filtered(renderer) -> None:
    """Black beside white, linear filter: halfway between them is linear 0.5 (filtering the
    encoded values would give srgb_to_linear(0.5) = 0.21); an sRGB 188 texel is linear 0.503."""
    black_white = np.array([[[0, 0, 0], [255, 255, 255]]], np.uint8)
    mesh = textured_grid(texture_of(black_white, Sampler("clamp", "clamp", LINEAR, LINEAR)), n=1)
    _, frame, _ = both(renderer, ambient_scene(64), mesh, "phong")
    middle = frame.rgb[32, 31:33, 0].mean()  # the pixels either side of u = 0.5
    assert abs(middle - 0.5) < 0.01 and abs(middle - srgb_to_linear(0.5)) > 0.25
    grey = np.full((2, 2, 3), 188, np.uint8)
    mesh = textured_grid(texture_of(grey, Sampler("clamp", "clamp", NEAREST, NEAREST)), n=1)
    _, frame, _ = both(renderer, ambient_scene(64), mesh, "flat")
    assert abs(frame.rgb[32, 32, 1] - srgb_to_linear(188 / 255)) <= LEVEL  # 0.503, not 188/255 = 0.737


def _corner_colours(frame) -> dict[str, np.ndarray]:
    """The colours at the centres of the four corner texels of the quad on screen."""
    rows, cols = np.nonzero(frame.alpha > 0)
    top, bottom, left, right = rows.min(), rows.max(), cols.min(), cols.max()
    at = lambda fy, fx: frame.rgb[int(top + fy * (bottom - top)), int(left + fx * (right - left))]  # noqa: E731
    return {"top-left": at(1 / 8, 1 / 8), "top-right": at(1 / 8, 7 / 8), "bottom-left": at(7 / 8, 1 / 8),
            "bottom-right": at(7 / 8, 7 / 8)}


UPRIGHT = {"top-left": (1, 0, 0), "top-right": (0, 1, 0), "bottom-left": (0, 0, 1), "bottom-right": (1, 1, 0)}


@pytest.mark.parametrize("source", ["glb", "gltf-file", "obj"])
def test_the_picture_is_upright(renderer, source: str) -> None:
    png = image_bytes(CORNERS)
    if source == "glb":
        mesh = load_mesh(quad_glb(png, sampler=sampler_dict("nearest")), "glb")
    elif source == "gltf-file":
        mesh = load_mesh(json.dumps(quad_gltf_with_uri("my%20tex.png")).encode(), "gltf",
                         siblings={"my tex.png": png})
    else:
        obj, mtl = quad_obj("map_Kd -clamp on -bm 0.5 my tex.png")
        mesh = load_mesh(obj, "obj", siblings={"quad.mtl": mtl, "my tex.png": png})
    assert mesh.notes == ()
    _, frame, _ = both(renderer, ambient_scene(), mesh, "phong")
    for corner, colour in _corner_colours(frame).items():  # linear filtering a pixel off the centre: 0.08
        np.testing.assert_allclose(colour, UPRIGHT[corner], atol=0.08, err_msg=corner)


LIT = [DirectionalLight(direction=(0.3, 0.4, 1.0), color=(0.9, 0.9, 0.9)),
       PointLight(position=(-0.6, 0.5, 0.8), color=(0.6, 0.5, 0.4), attenuation=(0.6, 0.3, 0.1))]


@pytest.mark.parametrize("mode", MODES)
def test_lit_textured_grid_matches_the_oracle(renderer, mode: str) -> None:
    """Diffuse and specular light on a textured grid (the Gouraud split per vertex, interpolated),
    seen at an angle in perspective: the texture coordinates are perspective-correct."""
    mesh = textured_grid(texture_of(CORNERS, Sampler("repeat", "repeat", NEAREST, NEAREST)), ks=0.5, m=20.0)
    scene = Scene(output=Output(width=96, height=96, samples=1), lights=LIT,
                  camera={"azimuth": 25.0, "elevation": 35.0, "zoom": 1.2})
    check(renderer, f"tex-lit-{mode}", scene, mesh, mode)


def test_a_black_texture_keeps_the_full_highlight(renderer) -> None:
    """Ks·Os·spec is never textured: black texels, Ks = 1, a light from the viewer: the peak is
    the light's intensity (1), as the oracle says, and there is nothing else."""
    black = np.zeros((2, 2, 3), np.uint8)
    mesh = textured_grid(texture_of(black), ks=1.0, kd=1.0, m=40.0, specular_color=(1.0, 1.0, 1.0))
    scene = Scene(output=Output(width=64, height=64, samples=1), camera=HEAD_ON, ambient=(0.3, 0.3, 0.3),
                  lights=[DirectionalLight(direction=(0.0, 0.0, 1.0), color=(1.0, 1.0, 1.0))])
    for mode in ("gouraud", "phong"):
        frame = check(renderer, f"tex-black-{mode}", scene, mesh, mode)
        assert frame.rgb.max() > 0.97 and frame.rgb[frame.alpha > 0].min() < 0.7


def test_a_white_texture_equals_no_texture_in_gouraud(renderer) -> None:
    """Without a texture the split is the lecture's Gouraud: a white texture changes nothing."""
    white = np.full((1, 1, 3), 255, np.uint8)
    textured = textured_grid(texture_of(white), ks=0.6, m=15.0)
    vertices, faces, _ = grid()
    part = FileMaterial("tex", (1.0, 1.0, 1.0), ks=0.6, m=15.0)
    plain = mesh_from_arrays(vertices, faces, name="plain", parts=(part,), face_parts=np.zeros(len(faces)))
    scene = Scene(output=Output(width=80, height=80, samples=1), lights=LIT, camera=HEAD_ON)
    _, with_texture, _ = both(renderer, scene, textured, "gouraud")
    plan, without, _ = both(renderer, scene, plain, "gouraud")
    assert not plan.variant.textured and "tex" not in plan.label
    assert np.abs(with_texture.rgb - without.rgb).max() < 1e-5  # float32 rounding of the sums


@pytest.mark.parametrize("filter_name", FILTERS)
@pytest.mark.parametrize("wrap", ["repeat", "clamp", "mirror"])
def test_wrap_modes_match_the_oracle(renderer, wrap: str, filter_name: str) -> None:
    """Coordinates over [-1, 2] (uv × 3 − 1): three copies, one texture and its edge, or mirrors."""
    gl = FILTERS[filter_name]
    mesh = textured_grid(texture_of(CORNERS, Sampler(wrap, wrap, gl, gl)), n=2, uv_scale=3.0)
    vertices, faces, uvs = grid(2, 3.0)
    mesh = mesh_from_arrays(vertices, faces, parts=mesh.materials.parts, face_parts=np.zeros(len(faces)),
                            corner_uvs=uvs - 1.0, textures=mesh.materials.textures)
    frame = check(renderer, f"tex-wrap-{wrap}-{filter_name}", ambient_scene(120), mesh, "phong")
    if wrap == "clamp":  # the quad's top-left at uv (-5/8, -5/8): the edge texel, red
        np.testing.assert_allclose(_corner_colours(frame)["top-left"], (1, 0, 0), atol=2 * LEVEL)


def test_texcoord_1_and_the_texture_transform(renderer) -> None:
    """texCoord 1 reads TEXCOORD_1; KHR_texture_transform (scale ½, offset ½: the bottom-right
    quarter of the texture) as the oracle samples it, and exactly as the same coordinates given
    by hand."""
    png = image_bytes(CORNERS)
    nearest = sampler_dict("nearest")
    by_hand = load_mesh(quad_glb(png, sampler=nearest), "glb")
    second = load_mesh(quad_glb(png, uv=np.zeros((4, 2)), extra_uv=[QUAD_UV], sampler=nearest,
                                texture_info={"index": 0, "texCoord": 1}), "glb")
    scene = ambient_scene()
    reference = check(renderer, "tex-by-hand", scene, by_hand, "phong")
    np.testing.assert_array_equal(check(renderer, "tex-texcoord1", scene, second, "phong").rgb, reference.rgb)
    transform = {"KHR_texture_transform": {"offset": [0.5, 0.5], "scale": [0.5, 0.5]}}
    info = {"index": 0, "extensions": transform}
    moved = load_mesh(quad_glb(png, sampler=nearest, texture_info=info), "glb")
    frame = check(renderer, "tex-transform", scene, moved, "phong")
    corners = _corner_colours(frame)
    assert frame.alpha.sum() == reference.alpha.sum()
    np.testing.assert_allclose(corners["bottom-right"], UPRIGHT["bottom-right"], atol=2 * LEVEL)
    grey = srgb_to_linear(188 / 255)  # texel (2, 2), where the quarter begins
    np.testing.assert_allclose(corners["top-left"], (grey, grey, grey), atol=2 * LEVEL)


def test_untextured_variants_have_no_texture_code(renderer) -> None:
    """The texture code is behind ``#define TEXTURED``, which only a textured mesh's variant has:
    the compiled untextured program has no sampler and no texture coordinates."""
    vertices, faces, _ = grid(2)
    plan = build_plan(ambient_scene(), mesh_from_arrays(vertices, faces), shading="gouraud")
    assert "#define TEXTURED" not in assemble(plan.variant)[1] and "tex" not in plan.label.split("+")
    program = renderer.programs.get(plan.variant)
    assert "u_texture" not in program and "in_uv" not in program
    textured = build_plan(ambient_scene(), textured_grid(texture_of(CORNERS), n=2), shading="gouraud")
    assert "#define TEXTURED" in assemble(textured.variant)[1] and "+tex+" in textured.label
    program = renderer.programs.get(textured.variant)
    assert "u_texture" in program and "in_uv" in program


ALPHA_COLUMNS = np.array([0, 100, 160, 255], np.uint8)  # opacity 0, 0.39, 0.63, 1 by column


def alpha_texture() -> bytes:
    rgba = np.zeros((4, 4, 4), np.uint8)
    rgba[:, :, 1], rgba[:, :, 3] = 255, ALPHA_COLUMNS[None, :]
    return image_bytes(rgba)


@pytest.mark.parametrize(("cutoff", "opacity", "columns"), [(0.5, 1.0, 2), (0.6, 1.0, 2), (0.7, 1.0, 1),
                                                              (0.5, 0.7, 1), (0.3, 1.0, 3)])
def test_alpha_mask_cutoffs_are_exact(renderer, cutoff: float, opacity: float, columns: int) -> None:
    """alphaMode MASK: the pixels drawn are the texel columns whose opacity × alpha reaches the
    cutoff — as many as the oracle draws, and that share of the quad's pixels."""
    material = {"alphaMode": "MASK", "alphaCutoff": cutoff}
    info = {"index": 0}
    glb = quad_glb(alpha_texture(), sampler=sampler_dict("nearest"), texture_info=info, material=material)
    mesh = load_mesh(glb, "glb")
    part = mesh.materials.parts[0]
    assert part.alpha_cutoff == cutoff and part.opacity == 1.0
    mesh = mesh_from_arrays(mesh.vertices, mesh.faces, parts=(replace(part, opacity=opacity),),
                            face_parts=mesh.materials.face_parts, corner_uvs=mesh.materials.corner_uvs,
                            textures=mesh.materials.textures)
    opaque = load_mesh(quad_glb(alpha_texture(), sampler=sampler_dict("nearest")), "glb")
    plan, frame, ref = both(renderer, ambient_scene(), mesh, "phong")
    assert "+mask+" in plan.label
    _, whole, _ = both(renderer, ambient_scene(), opaque, "phong")
    assert int((frame.alpha > 0).sum()) == int((ref.alpha > 0).sum())
    share = (frame.alpha > 0).sum() / (whole.alpha > 0).sum()
    assert abs(share - columns / 4) < 0.03  # pixel rows on texel edges
    compare_float(f"tex-mask-{cutoff}-{opacity}", frame.rgb, frame.alpha, ref.rgb, ref.alpha)


def test_a_masked_part_shows_what_is_behind_it(renderer) -> None:
    """The discard comes before the depth test: through the masked columns the quad behind shows."""
    front = load_mesh(quad_glb(alpha_texture(), sampler=sampler_dict("nearest"),
                               material={"alphaMode": "MASK"}), "glb")
    back_vertices = front.vertices * [1.2, 1.2, 1.0] + [0.0, 0.0, -0.5]
    vertices = np.r_[front.vertices, back_vertices]
    faces = np.r_[front.faces, front.faces + len(front.vertices)]
    parts = (front.materials.parts[0], FileMaterial("behind", diffuse_color=(1.0, 0.1, 0.1)))
    uvs = np.r_[front.materials.corner_uvs, front.materials.corner_uvs]
    mesh = mesh_from_arrays(vertices, faces, parts=parts, face_parts=[0, 0, 1, 1], corner_uvs=uvs,
                            textures=(front.materials.textures[0], None))
    for mode in MODES:
        scene = ambient_scene(camera={**HEAD_ON, "zoom": 1.0})
        frame = check(renderer, f"tex-mask-behind-{mode}", scene, mesh, mode)
        red = (frame.rgb[:, :, 0] > 0.9) & (frame.rgb[:, :, 1] < 0.2)
        assert red.sum() > 0.4 * (frame.alpha > 0).sum()  # the two masked columns and the rim


def test_an_unlit_material_is_its_texture(renderer) -> None:
    """KHR_materials_unlit: I = Od (factor × texel), whatever the lights and the ambient light."""
    unlit = {"extensions": {"KHR_materials_unlit": {}}}
    mesh = load_mesh(quad_glb(image_bytes(CORNERS), sampler=sampler_dict("nearest"), material=unlit), "glb")
    assert mesh.materials.parts[0].unlit and mesh.notes == ()
    scene = Scene(output=Output(width=96, height=96, samples=1), lights=LIT, ambient=(0.2, 0.2, 0.2),
                  camera=HEAD_ON)
    for mode in MODES:
        frame = check(renderer, f"tex-unlit-{mode}", scene, mesh, mode)
        for corner, colour in _corner_colours(frame).items():
            np.testing.assert_allclose(colour, UPRIGHT[corner], atol=2 * LEVEL, err_msg=corner)


def test_emission_is_added_unlit(renderer) -> None:
    """glTF emissiveFactor: E added to I after the sum, never textured — on a black texture with
    no light the picture is E exactly, and lit it matches the oracle in every mode."""
    black = image_bytes(np.zeros((2, 2, 3), np.uint8))
    mesh = load_mesh(quad_glb(black, material={"emissiveFactor": [0.25, 0.5, 0.0]}), "glb")
    assert mesh.materials.parts[0].emission == (0.25, 0.5, 0.0)
    _, frame, _ = both(renderer, ambient_scene(64), mesh, "flat")
    covered = frame.rgb[frame.alpha > 0]
    assert len(covered) > 1000
    np.testing.assert_allclose(covered, np.broadcast_to([0.25, 0.5, 0.0], covered.shape), atol=1e-6)
    lit = Scene(output=Output(width=80, height=80, samples=1), lights=LIT, camera=HEAD_ON)
    for mode in MODES:
        check(renderer, f"tex-emission-{mode}", lit, mesh, mode)
