"""Tone ``fit``'s bound (issue 20 item 9, app/plan/tone_bound.py): never below what the model gives
at any normal and any point of the mesh's bounding sphere (random light sets, the model evaluated
by the oracle's float64 equations), tight enough to use the range (eight lights around the model:
brightest pixel 81/255 with the plain bound), never dimmer than the plain bound, and scaled by each
part's brightest texel rather than 1."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app import pipeline
from app.mesh import load_builtin, load_mesh
from app.oracle import render_reference
from app.oracle.illumination import illuminate
from app.plan import build_plan
from app.plan.lighting import intensity_bound
from app.plan.tone_bound import sphere_grid
from app.scene import Camera, DirectionalLight, Material, Output, PointLight, Scene
from tests.textured_files import image_bytes, quad_glb

SPHERE = load_builtin("icosphere4")


def eight_lights(size: int = 96) -> Scene:
    """The issue's scene: eight directional lights of 1.5 around the model, ks 0.6, m 30."""
    lights = [DirectionalLight(direction=(float(np.cos(a)), 0.6, float(np.sin(a))), color=(1.5, 1.5, 1.5))
              for a in np.linspace(0.0, 6.0, 8)]
    return Scene(output=Output(width=size, height=size, samples=1, tone="fit"), lights=lights,
                 material=Material(ks=0.6, m=30.0))


def sampled_peak(scene: Scene, count: int, seed: int) -> float:
    """The largest channel the fitted model gives at ``count`` random unit normals and points of
    the unit ball (every point and normal the bound covers), in float64."""
    lighting = build_plan(scene, SPHERE).lighting
    rng = np.random.default_rng(seed)
    normals = rng.normal(size=(count, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    points = rng.normal(size=(count, 3))
    points *= (rng.random(count) ** (1 / 3) / np.linalg.norm(points, axis=1))[:, None]
    return float(illuminate(lighting, points, normals).max())


def test_the_grid_covers_the_sphere_within_its_radius() -> None:
    grid, delta = sphere_grid()
    probes = np.random.default_rng(1).normal(size=(20000, 3))
    probes /= np.linalg.norm(probes, axis=1, keepdims=True)
    nearest = np.arccos(np.clip((probes @ grid.T).max(axis=1), -1.0, 1.0))
    assert nearest.max() <= delta
    assert 0.03 < delta < 0.05  # 32 cells a face: about 2.5 degrees, the bound's slack


light_sets = st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.1, 2.0))
                      .filter(lambda t: abs(t[0]) + abs(t[1]) + abs(t[2]) > 0.1), min_size=1, max_size=8)


@given(lights=light_sets, ks=st.floats(0.0, 1.0), m=st.sampled_from([0.0, 0.5, 3.0, 30.0, 300.0]),
       model=st.sampled_from(["phong", "blinn"]), viewer=st.sampled_from(["local", "infinite"]),
       point=st.booleans(), seed=st.integers(0, 1000))
def test_the_fitted_model_never_exceeds_one(lights, ks, m, model, viewer, point, seed) -> None:
    """Random light sets: the fitted intensity at 4000 random normals and points is at most 1."""
    directional = [DirectionalLight(direction=(x, y, z), color=(c, 0.8 * c, 0.5 * c))
                   for x, y, z, c in lights]
    points = [PointLight(position=(0.0, 2.0, 1.5), color=(1.0, 1.0, 1.0))] if point else []
    scene = Scene(output=Output(tone="fit"), lights=directional + points, specular_model=model, viewer=viewer,
                  material=Material(ks=ks, m=m))
    assert sampled_peak(scene, 4000, seed) <= 1.0 + 1e-9


def test_eight_lights_use_the_range() -> None:
    """The plain bound sums 8 × 1.5 at normal incidence (peak 81/255 on the GPU); the bound over
    normals is reached within 25 % at some sampled normal (the slack: the grid's 2.5° taken off every
    angle, which widens the m = 30 lobes), and so is the picture's brightest pixel (0.78 here)."""
    scene = eight_lights()
    lighting = build_plan(scene, SPHERE).lighting
    assert intensity_bound(lighting, tight=False).max() / intensity_bound(lighting).max() > 2.0
    assert sampled_peak(scene, 100_000, 0) >= 0.75
    reference = render_reference(scene, SPHERE)
    assert 0.75 <= reference.rgb.max() <= 1.0 + 1e-9


def test_eight_lights_on_the_gpu_are_bright_and_unclipped(renderer) -> None:
    scene = eight_lights(128)
    pixels = pipeline.render_png(renderer, scene, SPHERE).to_numpy()
    assert 190 <= pixels.max() <= 255  # 81 with the plain bound
    frame = renderer.render(scene, SPHERE)
    assert frame.rgb.max() <= 1.0 + 1e-5


@pytest.mark.parametrize("name", ["icosphere4", "cube", "teapot"])
def test_studio_thumbnails_are_no_dimmer(name: str) -> None:
    """The studio preset's fit factor is at least the plain bound's (the image scales with it)."""
    mesh = load_builtin(name)
    scene = Scene.model_validate({"preset": "studio", "output": {"width": 64, "height": 64}})
    lighting = build_plan(scene, mesh).lighting
    assert lighting.fit_factor is not None
    plain = intensity_bound(lighting, tight=False).max()
    tight = intensity_bound(lighting).max()
    assert tight <= plain + 1e-12  # both in fitted units: the fitted bound is 1
    assert tight == pytest.approx(1.0, abs=1e-9)


def test_the_bound_takes_the_brightest_texel() -> None:
    """A texture no brighter than sRGB 128 (linear 0.216): the fit scales it to the range instead of
    leaving it at a fifth of it."""
    rgb = np.zeros((4, 4, 3), np.uint8)
    rgb[1:3, 1:3] = (128, 100, 60)
    mesh = load_mesh(quad_glb(image_bytes(rgb)), "glb")
    scene = Scene(output=Output(width=64, height=64, samples=1, tone="fit"), ambient=(1.0, 1.0, 1.0),
                  lights=[DirectionalLight(direction=(0.0, 0.0, 1.0))], camera=Camera(azimuth=0, elevation=0))
    plan = build_plan(scene, mesh)
    (texture,) = [t for t in plan.lighting.table.textures if t is not None]
    assert texture.brightest == pytest.approx((0.2158605, 0.1274377, 0.0451862), abs=1e-6)
    reference = render_reference(scene, mesh)
    assert 0.9 <= reference.rgb.max() <= 1.0 + 1e-9
