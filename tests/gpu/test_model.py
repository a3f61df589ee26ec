"""Every term of the illumination model, checked against the formula written out by hand.

The mesh is a square facing the camera (N = +Z); with an orthographic camera on +Z and an
infinite viewer, V = +Z at every pixel, so each term has a closed form. Removing or changing a
term in the shader (or in the reference) makes its test fail.
"""

from __future__ import annotations

import math

import numpy as np
import png as pypng
import pytest

from app.image.png import decode_png
from app.mesh import mesh_from_arrays
from app.oracle import render_reference
from app.pipeline import render_png
from app.scene import DepthCue, DirectionalLight, Material, Output, PointLight, Scene

SQUARE = mesh_from_arrays(
    np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]),
    np.array([[0, 1, 2], [0, 2, 3]]),
    name="square",
)
FRONT = {"projection": "orthographic", "azimuth": 0.0, "elevation": 0.0}
OUT = Output(width=65, height=65, samples=1)  # odd: the centre pixel is the centre
OD = (0.2, 0.5, 0.8)
OS = (1.0, 0.6, 0.1)


def scene(**kw) -> Scene:
    base = {
        "camera": FRONT,
        "output": OUT,
        "viewer": "infinite",
        "ambient": (0.0, 0.0, 0.0),
        "material": Material(ka=0.0, kd=0.0, ks=0.0, diffuse_color=OD, specular_color=OS),
    }
    base.update(kw)
    return Scene.model_validate(base)


def centre(renderer, s: Scene, mode: str = "phong") -> np.ndarray:
    frame = renderer.render(s, SQUARE, shading=mode)
    h, w = frame.alpha.shape
    assert frame.alpha[h // 2, w // 2] == 1.0
    return frame.rgb[h // 2, w // 2].astype(np.float64)


def light_at(theta_deg: float, **kw) -> DirectionalLight:
    t = math.radians(theta_deg)
    return DirectionalLight(direction=(0.0, math.sin(t), math.cos(t)), **kw)


TOL = 2e-5


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_ambient(renderer, mode: str) -> None:
    s = scene(
        lights=[], ambient=(1.0, 0.5, 0.25), material=Material(ka=0.5, kd=0.9, ks=0.9, diffuse_color=OD)
    )
    np.testing.assert_allclose(centre(renderer, s, mode), 0.5 * np.array(OD) * [1.0, 0.5, 0.25], atol=TOL)


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_lambert_diffuse(renderer, mode: str) -> None:
    s = scene(
        lights=[light_at(60.0, color=(1.0, 0.8, 0.6))], material=Material(kd=0.7, ks=0.0, diffuse_color=OD)
    )
    expected = 0.7 * np.array(OD) * math.cos(math.radians(60.0)) * np.array([1.0, 0.8, 0.6])
    np.testing.assert_allclose(centre(renderer, s, mode), expected, atol=TOL)


def test_phong_specular_uses_reflection_vector(renderer) -> None:
    s = scene(lights=[light_at(20.0)], material=Material(kd=0.0, ks=0.8, m=7.0, specular_color=OS))
    expected = 0.8 * np.array(OS) * math.cos(math.radians(20.0)) ** 7  # R.V = cos(theta)
    np.testing.assert_allclose(centre(renderer, s), expected, atol=TOL)


def test_blinn_specular_uses_half_vector(renderer) -> None:
    s = scene(
        lights=[light_at(20.0)],
        specular_model="blinn",
        material=Material(kd=0.0, ks=0.8, m=7.0, specular_color=OS),
    )
    expected = 0.8 * np.array(OS) * math.cos(math.radians(10.0)) ** 7  # N.H = cos(theta / 2)
    np.testing.assert_allclose(centre(renderer, s), expected, atol=TOL)


def test_specular_colour_is_os_not_od(renderer) -> None:
    s = scene(
        lights=[light_at(0.0)], material=Material(kd=0.5, ks=0.5, m=3.0, diffuse_color=OD, specular_color=OS)
    )
    expected = 0.5 * np.array(OD) + 0.5 * np.array(OS)
    np.testing.assert_allclose(centre(renderer, s), expected, atol=TOL)


def test_no_specular_when_light_is_behind(renderer) -> None:
    s = scene(lights=[light_at(100.0)], material=Material(kd=0.5, ks=1.0, m=1.0))
    np.testing.assert_allclose(centre(renderer, s), 0.0, atol=TOL)


@pytest.mark.parametrize(
    ("c", "d"), [((0.2, 0.1, 0.05), 2.0), ((1.0, 0.0, 0.0), 3.0), ((0.0, 0.0, 0.5), 4.0)]
)
def test_point_light_attenuation(renderer, c, d: float) -> None:
    s = scene(lights=[PointLight(position=(0.0, 0.0, d), attenuation=c)], material=Material(kd=1.0, ks=0.0))
    f_att = min(1.0, 1.0 / (c[0] + c[1] * d + c[2] * d * d))
    np.testing.assert_allclose(centre(renderer, s), f_att * np.array((0.8, 0.8, 0.8)), atol=TOL)


def test_attenuation_in_mesh_units(renderer) -> None:
    """coordinates="mesh": positions and distances in the file's units (the square has radius sqrt 2)."""
    big = mesh_from_arrays(SQUARE.vertices * 10.0 + [5.0, 0.0, 0.0], SQUARE.faces, name="big")
    s = scene(
        coordinates="mesh",
        lights=[PointLight(position=(5.0, 0.0, 20.0), attenuation=(0.0, 0.1, 0.0))],
        material=Material(kd=1.0, ks=0.0),
    )
    frame = renderer.render(s, big, shading="phong")
    h, w = frame.alpha.shape
    np.testing.assert_allclose(frame.rgb[h // 2, w // 2], 0.5 * 0.8, atol=TOL)  # 1 / (0.1 * 20)


def test_lights_sum(renderer) -> None:
    a, b = light_at(30.0, color=(0.5, 0.2, 0.1)), light_at(-50.0, color=(0.1, 0.4, 0.9))
    material = Material(kd=0.6, ks=0.4, m=5.0, diffuse_color=OD, specular_color=OS)
    both = centre(renderer, scene(lights=[a, b], material=material))
    separate = centre(renderer, scene(lights=[a], material=material)) + centre(
        renderer, scene(lights=[b], material=material)
    )
    np.testing.assert_allclose(both, separate, atol=TOL)
    assert both.max() > centre(renderer, scene(lights=[a], material=material)).max() + 0.05


def test_local_viewer_differs_from_infinite_and_matches_reference(renderer) -> None:
    material = Material(kd=0.0, ks=1.0, m=20.0)
    persp = {"projection": "perspective", "azimuth": 0.0, "elevation": 0.0, "fov": 60.0}
    local = scene(lights=[light_at(0.0)], material=material, viewer="local", camera=persp)
    infinite = scene(lights=[light_at(0.0)], material=material, viewer="infinite", camera=persp)
    f_local = renderer.render(local, SQUARE, shading="phong")
    f_inf = renderer.render(infinite, SQUARE, shading="phong")
    covered = f_local.alpha > 0
    np.testing.assert_allclose(f_inf.rgb[covered], 1.0, atol=TOL)  # R = V = N everywhere
    assert f_local.rgb[covered].min() < 0.5  # the highlight falls off away from the centre
    ref = render_reference(local, SQUARE, "phong")
    np.testing.assert_allclose(f_local.rgb[covered], ref.rgb[covered], atol=2 / 255)


def test_depth_cue(renderer) -> None:
    cue = DepthCue(color=(0.0, 0.5, 1.0), s_front=0.9, s_back=0.1, front=0.0, back=1.0)
    lit = scene(lights=[light_at(0.0)], material=Material(kd=0.8, ks=0.0, diffuse_color=OD))
    cued = lit.model_copy(update={"depth_cue": cue})
    plain = centre(renderer, lit)
    s = 0.5 * (0.9 + 0.1)  # the square sits at the middle of the bounding sphere's depth range
    np.testing.assert_allclose(centre(renderer, cued), s * plain + (1 - s) * np.array(cue.color), atol=1e-4)


def _png_centre(renderer, s: Scene) -> np.ndarray:
    image = decode_png(render_png(renderer, s, SQUARE).png)
    return image[image.shape[0] // 2, image.shape[1] // 2].astype(np.float64)


def test_tone_modes(renderer) -> None:
    bright = [light_at(0.0, color=(3.0, 1.5, 0.5))]
    material = Material(kd=1.0, ks=0.0, diffuse_color=(1.0, 1.0, 1.0))
    intensity = np.array([3.0, 1.5, 0.5])
    clamp = _png_centre(
        renderer, scene(lights=bright, material=material, output=OUT.model_copy(update={"tone": "clamp"}))
    )
    np.testing.assert_allclose(clamp, np.rint(np.minimum(intensity, 1) * 255), atol=0.5)
    norm = _png_centre(
        renderer, scene(lights=bright, material=material, output=OUT.model_copy(update={"tone": "normalize"}))
    )
    np.testing.assert_allclose(norm, np.rint(intensity / 3.0 * 255), atol=0.5)
    log_out = OUT.model_copy(update={"tone": "log", "log_k": 4.0})
    log = _png_centre(renderer, scene(lights=bright, material=material, output=log_out))
    expected = np.minimum(np.log1p(4 * intensity) / np.log1p(4), 1.0)
    np.testing.assert_allclose(log, np.rint(expected * 255), atol=0.5)


def test_sixteen_bit_output(renderer) -> None:
    s = scene(
        lights=[light_at(60.0)], material=Material(kd=0.7, ks=0.0), output=OUT.model_copy(update={"bits": 16})
    )
    data = render_png(renderer, s, SQUARE).png
    width, height, rows, info = pypng.Reader(bytes=data).read()
    assert info["bitdepth"] == 16
    pixels = np.array(list(rows), dtype=np.float64).reshape(height, width, 3)
    expected = 0.7 * 0.8 * 0.5
    np.testing.assert_allclose(pixels[height // 2, width // 2], round(expected * 65535), atol=2)


def test_transparent_and_coloured_background(renderer) -> None:
    wide = OUT.model_copy(update={"width": 97})  # the square leaves columns of background
    lit = scene(lights=[light_at(0.0)], material=Material(kd=0.5, ks=0.0))
    rgba = decode_png(
        render_png(
            renderer, lit.model_copy(update={"output": wide.model_copy(update={"transparent": True})}), SQUARE
        ).png
    )
    assert rgba.shape == (65, 97, 4)
    assert rgba[32, 0, 3] == 0 and rgba[32, 48, 3] == 255
    rgb = decode_png(
        render_png(
            renderer,
            lit.model_copy(update={"output": wide.model_copy(update={"background": (1.0, 0.5, 0.0)})}),
            SQUARE,
        ).png
    )
    assert rgb.shape == (65, 97, 3)
    assert tuple(rgb[32, 0]) == (255, 128, 0)
