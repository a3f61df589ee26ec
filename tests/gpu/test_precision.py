"""The framebuffer by need (DESIGN.md §3, precision): every precision within the reference
tolerance; unorm8 and float32 differ only where the MSAA samples of a pixel differ, by at most
one level; sRGB8 and the float path within one level; auto's choices; tone ``fit`` keeps every
intensity at or under 1 on the 8-bit path."""

from __future__ import annotations

import numpy as np
import pytest

from app import pipeline
from app.mesh import load_builtin
from app.oracle import render_reference
from app.plan import build_plan
from app.plan.frame_plan import choose_target
from app.scene import DirectionalLight, Output, PointLight, Scene
from tests.imagecheck import compare_float

MODES = ["flat", "gouraud", "phong"]
LIGHTS = [
    DirectionalLight(direction=(-0.5, 0.7, 0.6), color=(0.8, 0.75, 0.7)),
    PointLight(position=(1.2, 0.8, 1.6), color=(0.6, 0.7, 1.0), attenuation=(0.3, 0.4, 0.2)),
]


def scene_for(mode: str, **output) -> Scene:
    out = Output(width=160, height=160, samples=1, **output)
    return Scene(output=out, lights=LIGHTS, shading=mode, camera={"azimuth": 35.0, "elevation": 25.0})


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize(
    ("precision", "tone"),
    [("unorm8", "clamp"), ("float16", "clamp"), ("float32", "clamp"), ("float16", "log"), ("unorm8", "fit")],
)
def test_each_precision_is_within_the_reference_tolerance(
    renderer, mode: str, precision: str, tone: str
) -> None:
    mesh = load_builtin("teapot")
    scene = scene_for(mode, precision=precision, tone=tone)
    result = pipeline.render_png(renderer, scene, mesh)
    assert result.precision == precision and result.variant.endswith(f"+{precision}")
    ref = render_reference(scene, mesh)  # with tone fit the plan scales the oracle's colours too
    expected = np.clip(ref.rgb, 0.0, None)
    if tone == "log":
        expected = np.log1p(scene.output.log_k * expected) / np.log1p(scene.output.log_k)
    actual = result.to_numpy().astype(np.float64) / 255.0
    name = f"precision-{precision}-{tone}-{mode}"
    compare_float(name, actual, ref.alpha, np.clip(expected, 0, 1), ref.alpha)


def _with(scene: Scene, **output) -> Scene:
    return scene.model_copy(update={"output": scene.output.model_copy(update=output)})


def _pixels(renderer, scene: Scene, precision: str, samples: int) -> np.ndarray:
    return pipeline.render_png(
        renderer, _with(scene, precision=precision, samples=samples), load_builtin("teapot")
    ).pixels


@pytest.mark.parametrize("mode", MODES)
def test_unorm8_differs_from_float32_only_where_msaa_samples_differ(renderer, mode: str) -> None:
    """Where no intensity exceeds 1 (one light of 0.7: at most 0.72 here). Above 1 the two differ
    by design: unorm8 clamps each sample before the resolve averages them (the mean of what is
    shown), float32 averages first and clamps the mean (docs/speed-accuracy.md)."""
    scene = scene_for(mode).model_copy(update={"lights": [DirectionalLight(color=(0.7, 0.7, 0.7))]})
    one = _pixels(renderer, scene, "unorm8", 1).astype(int)
    np.testing.assert_array_equal(one, _pixels(renderer, scene, "float32", 1))  # one sample: one rounding
    eight = _pixels(renderer, scene, "unorm8", 4).astype(int)
    floats = _pixels(renderer, scene, "float32", 4).astype(int)
    difference = np.abs(eight - floats).max(axis=2)
    assert difference.max() <= 1
    if mode == "flat":  # one value per triangle: the samples of a pixel differ only on its edges
        frame_ms = renderer.render(_with(scene, samples=4), load_builtin("teapot"))
        frame_one = renderer.render(scene, load_builtin("teapot"))
        samples_differ = np.abs(frame_ms.rgb * frame_ms.alpha[..., None]
                                - frame_one.rgb * frame_one.alpha[..., None]).max(axis=2) > 1e-6
        assert (difference > 0).any() and not (difference > 0)[~samples_differ].any()


@pytest.mark.parametrize("samples", [1, 4])
@pytest.mark.parametrize("background", [(0.0, 0.0, 0.0), (0.2, 0.5, 0.9)])
def test_srgb8_is_the_float_path_within_one_level(renderer, samples: int, background) -> None:
    """sRGB output (the studio look) on the SRGB8_ALPHA8 target, resolved by the driver in linear
    light, against the float32 path composited in linear light and encoded on the host: at most
    one level anywhere, silhouettes included (where encoding before compositing was up to 59
    levels darker). The driver's linear-to-sRGB conversion is an approximation, not correctly
    rounded: some interior pixels move by one level even with one sample."""
    output = {"width": 128, "height": 128, "samples": samples, "background": background}
    scene = Scene(preset="studio", output=output)
    mesh = load_builtin("teapot")
    auto = pipeline.render_png(renderer, scene, mesh)
    assert auto.precision == "srgb8" and auto.variant.endswith("+srgb8")
    floats = pipeline.render_png(renderer, _with(scene, precision="float32"), mesh)
    difference = np.abs(auto.pixels.astype(int) - floats.pixels.astype(int)).max(axis=2)
    assert difference.max() <= 1
    assert (difference > 0).mean() < 0.15
    alpha = renderer.render(_with(scene, precision="float32"), mesh).alpha
    assert (alpha > 0).mean() > 0.2  # the teapot fills much of the frame
    if samples > 1:  # and the silhouette's partly covered pixels are among those compared
        assert ((alpha > 0) & (alpha < 1)).sum() > 100


def test_auto_picks_the_cheapest_target_the_output_needs() -> None:
    assert choose_target(Output()) == ("unorm8", "bytes")
    assert choose_target(Output(tone="fit", background=(0.2, 0.3, 0.4))) == ("unorm8", "bytes")
    assert choose_target(Output(tone="normalize")) == ("float16", "float")
    assert choose_target(Output(tone="log")) == ("float16", "float")
    assert choose_target(Output(bits=16)) == ("float32", "float")
    assert choose_target(Output(transparent=True)) == ("float16", "float")
    assert choose_target(Output(srgb=True)) == ("srgb8", "bytes")
    assert choose_target(Output(srgb=True, tone="fit", precision="float16")) == ("float16", "float")
    assert choose_target(Output(precision="float32")) == ("float32", "clamp8")  # bit for bit the host's
    with pytest.raises(ValueError, match="unorm8 needs tone clamp or fit"):
        Output(precision="unorm8", tone="normalize")


def test_fit_scales_the_coefficients_so_nothing_clips(renderer) -> None:
    """Three strong lights: clamp saturates, fit stays at or under 1 everywhere (its bound is
    analytic, so the brightest pixel reaches it only where every light peaks on one point)."""
    bright = [DirectionalLight(direction=tuple(d), color=(1.5, 1.2, 1.0)) for d in np.eye(3)]
    mesh = load_builtin("icosphere4")
    fit = Scene(output=Output(width=128, height=128, samples=1, tone="fit"), lights=bright)
    plan = build_plan(fit, mesh)
    assert plan.precision == "unorm8" and plan.lighting.fit_factor is not None
    frame = renderer.render(fit, mesh)
    assert frame.rgb.max() <= 1.0 + 1e-5 and frame.rgb.max() > 0.3
    clamp = renderer.render(_with(fit, tone="clamp"), mesh)
    assert (clamp.rgb > 1.0).any()  # the same scene clips without fit
    fitted = pipeline.render_png(renderer, fit, mesh).to_numpy()
    assert fitted.max() < 255  # the bound is not reached by this sphere: darker than normalize
