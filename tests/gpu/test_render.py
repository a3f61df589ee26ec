"""GL output against the float64 reference (app/reference.py), per shading mode.

Tolerance (issue 2): |difference| <= 2/255 on >= 99.5 % of the pixels covered in both images,
256x256, no MSAA. Runs on the backend of $FACET_GL_BACKEND (EGL, then OSMesa in `make test`).
"""

from __future__ import annotations

import numpy as np
import pytest

from app.mesh import load_builtin
from app.oracle import analytic_sphere, render_reference
from app.scene import DepthCue, DirectionalLight, Output, PointLight, Scene
from tests.imagecheck import LEVEL, compare_float

MODES = ["flat", "gouraud", "phong"]
ONE_SAMPLE = Output(width=256, height=256, samples=1)

RICH = Scene(
    output=ONE_SAMPLE,
    lights=[
        DirectionalLight(direction=(-0.5, 0.7, 0.6), color=(0.7, 0.6, 0.5)),
        PointLight(position=(1.2, 0.8, 1.6), color=(0.6, 0.7, 1.0), attenuation=(0.3, 0.4, 0.2)),
    ],
    specular_model="blinn",
    depth_cue=DepthCue(color=(0.05, 0.1, 0.2), s_front=1.0, s_back=0.3),
)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("mesh_name", ["icosphere3", "teapot", "apex"])
def test_matches_reference(renderer, mesh_name: str, mode: str) -> None:
    mesh = load_builtin(mesh_name)
    scene = Scene(output=ONE_SAMPLE, camera={"azimuth": 35.0, "elevation": 25.0})
    frame = renderer.render(scene, mesh, shading=mode)
    ref = render_reference(scene, mesh, mode)
    compare_float(f"ref-{mesh_name}-{mode}", frame.rgb, frame.alpha, ref.rgb, ref.alpha)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("mesh_name", ["teapot", "bump", "sheet"])
def test_rich_scene_matches_reference(renderer, mesh_name: str, mode: str) -> None:
    """Point + directional lights, Blinn, depth cue; open meshes show back faces (two-sided)."""
    mesh = load_builtin(mesh_name)
    scene = RICH.model_copy(update={"camera": RICH.camera.model_copy(update={"elevation": -20.0})})
    frame = renderer.render(scene, mesh, shading=mode)
    ref = render_reference(scene, mesh, mode)
    compare_float(f"rich-{mesh_name}-{mode}", frame.rgb, frame.alpha, ref.rgb, ref.alpha)


def test_coverage_matches_reference(renderer) -> None:
    mesh = load_builtin("teapot")
    scene = Scene(output=ONE_SAMPLE)
    frame = renderer.render(scene, mesh, shading="flat")
    ref = render_reference(scene, mesh, "flat")
    mismatch = ((frame.alpha > 0) != (ref.alpha > 0)).sum()
    assert mismatch <= 0.005 * (ref.alpha > 0).sum()


def test_phong_icosphere5_against_analytic_sphere(renderer) -> None:
    scene = Scene(output=ONE_SAMPLE)
    frame = renderer.render(scene, load_builtin("icosphere5"), shading="phong")
    truth = analytic_sphere(scene)
    both = (frame.alpha > 0) & (truth.alpha > 0)
    rmse = np.sqrt(((frame.rgb - truth.rgb)[both] ** 2).mean())
    assert rmse < 1.0 * LEVEL
    assert both.sum() > 0.95 * (truth.alpha > 0).sum()


def test_modes_differ_on_coarse_sphere(renderer) -> None:
    """Flat, Gouraud and Phong are different algorithms: on icosphere1 they must disagree."""
    mesh = load_builtin("icosphere1")
    scene = Scene(output=ONE_SAMPLE)
    images = {mode: renderer.render(scene, mesh, shading=mode).rgb for mode in MODES}
    assert np.abs(images["flat"] - images["gouraud"]).max() > 0.1
    assert np.abs(images["gouraud"] - images["phong"]).max() > 0.1


def test_msaa_smooths_the_silhouette(renderer) -> None:
    mesh = load_builtin("icosphere4")
    sharp = renderer.render(Scene(output=ONE_SAMPLE), mesh)
    smooth = renderer.render(Scene(output=Output(width=256, height=256, samples=4)), mesh)
    partial = (smooth.alpha > 0.01) & (smooth.alpha < 0.99)
    assert smooth.samples == min(4, renderer.ctx.max_samples)
    assert partial.sum() > 200  # fractional coverage along the silhouette
    assert set(np.unique(sharp.alpha)) <= {0.0, 1.0}
    interior = ((sharp.alpha > 0) & (smooth.alpha > 0.999)).astype(np.float32)
    compare_float("msaa-interior", smooth.rgb, interior, sharp.rgb, interior, fraction=0.999)


def test_all_pixels_finite(renderer) -> None:
    frame = renderer.render(RICH, load_builtin("teapot"))
    assert np.isfinite(frame.rgb).all()
    assert np.isfinite(frame.alpha).all()


def test_many_output_sizes_reuse_and_drop_targets(renderer) -> None:
    """More sizes than the target cache holds: old targets are released, every size renders."""
    mesh = load_builtin("icosphere1")
    for i in range(12):
        out = Output(width=16 + i, height=20 + i, samples=1 + i % 2)
        frame = renderer.render(Scene(output=out), mesh)
        assert frame.rgb.shape == (20 + i, 16 + i, 3) and frame.alpha.max() > 0
