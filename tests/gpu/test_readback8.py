"""The GPU 8-bit read back (app/renderer_8bit.py, shaders/clamp8.comp) against the host path.

``GLRenderer.render_8bit`` must equal ``clamp_to_8bit`` of the float frame bit for bit: on crafted
float images full of the pixels the float32 path gets wrong (values within a few ulps of every
k + 1/2 level, partial coverage, NaN, Inf, values over 1), on real renders of every shading mode,
light kind and sample count, and when the list of unsure pixels overflows.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.gpu import GLRenderer
from app.gpu import readback8 as renderer_8bit
from app.image.tone import clamp_to_8bit, plain_8bit, unpremultiply
from app.mesh import load_builtin
from app.scene import Output, Scene

OUTPUT = Output()


def _adversarial(height: int, width: int, seed: int) -> np.ndarray:
    """Premultiplied float32 RGBA, top row first, mostly opaque, with every hard case."""
    rng = np.random.default_rng(seed)
    levels = rng.integers(0, 255, (height, width, 3)) + 0.5
    ulps = rng.integers(-4, 5, (height, width, 3)).astype(np.float32)
    near_tie = (levels / 255.0).astype(np.float32)
    near_tie = near_tie + ulps * np.spacing(near_tie)
    rgb = np.where(rng.random((height, width, 3)) < 0.5, near_tie, rng.random((height, width, 3)) * 1.5)
    alpha = np.ones((height, width), np.float32)
    kind = rng.random((height, width))
    alpha[kind < 0.15] = 0.0
    partial = (kind >= 0.15) & (kind < 0.3)
    alpha[partial] = rng.choice([0.25, 0.5, 0.75, 1e-7, 1 - 2**-24], partial.sum())
    rgba = np.concatenate([rgb * alpha[..., None], alpha[..., None]], axis=2).astype(np.float32)
    specials = [np.nan, np.inf, -np.inf, -0.0, 1.0, 0.0, 1e30, -1.0]
    spots = rng.integers(0, height * width, 8)
    rgba.reshape(-1, 4)[spots, rng.integers(0, 3, 8)] = specials
    return rgba


def _host(rgba: np.ndarray) -> np.ndarray:
    return clamp_to_8bit(*unpremultiply(rgba), OUTPUT)


def _gpu(renderer: GLRenderer, rgba: np.ndarray) -> tuple[np.ndarray | None, int]:
    height, width = rgba.shape[:2]
    texture = renderer.targets.float_texture(width, height)
    try:
        texture.write(np.ascontiguousarray(rgba[::-1]).tobytes())  # GL rows are bottom first
        result = renderer._clamp8.read(texture, 1, OUTPUT)
    finally:
        texture.release()
    return result, renderer._clamp8.last_unsure


@pytest.mark.filterwarnings("ignore:invalid value encountered in cast")  # the NaN pixels, on both paths
@pytest.mark.parametrize("height,width,seed", [(64, 64, 0), (37, 23, 1), (1, 1, 2), (5, 3, 3), (256, 256, 4)])
def test_adversarial_images_equal_the_host_path(
    renderer: GLRenderer, monkeypatch: pytest.MonkeyPatch, height: int, width: int, seed: int
) -> None:
    monkeypatch.setattr(renderer_8bit, "unsure_capacity", lambda width, height: width * height)
    renderer._clamp8.release()  # room to list every pixel: here nearly half are unsure
    rgba = _adversarial(height, width, seed)
    try:
        gpu, unsure = _gpu(renderer, rgba)
    finally:
        renderer._clamp8.release()
    assert gpu is not None
    expected = _host(rgba)
    assert gpu.shape == expected.shape == (height, width, 3) and gpu.dtype == np.uint8
    assert np.array_equal(gpu, expected), f"{np.count_nonzero(gpu != expected)} channel values differ"
    if height * width >= 64:
        assert unsure > 0.1 * height * width  # the host's redo path was exercised


def test_unsure_pixels_exist_only_where_the_float32_path_is_unsure(renderer: GLRenderer) -> None:
    rgba = np.zeros((8, 8, 4), np.float32)
    rgba[..., 3] = 1.0
    rgba[:4, :, :3] = 0.3  # float32(0.3) * 255 = 76.500003: next to a tie, unsure
    rgba[4:, :, :3] = 0.25  # 63.75: sure
    gpu, unsure = _gpu(renderer, rgba)
    assert unsure == 32
    assert gpu is not None and np.array_equal(gpu, _host(rgba))
    assert np.all(gpu[:4] == 77) and np.all(gpu[4:] == 64)


def test_an_overflowing_unsure_list_falls_back_to_the_float_path(
    renderer: GLRenderer, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(renderer_8bit, "unsure_capacity", lambda width, height: 16)
    renderer._clamp8.release()  # buffers sized by the patched capacity
    try:
        rgba = _adversarial(32, 32, 5)
        assert _gpu(renderer, rgba)[0] is None
        before = renderer._clamp8.fallbacks
        scene = Scene(output={"width": 48, "height": 40})
        mesh = load_builtin("teapot")
        fast = renderer.render_8bit(scene, mesh)
        frame = renderer.render(scene, mesh)
        assert renderer._clamp8.fallbacks == before + 1
        assert np.array_equal(fast.rgb8, clamp_to_8bit(frame.rgb, frame.alpha, scene.output))
    finally:
        renderer._clamp8.release()


RICH_LIGHTS = [
    {"type": "directional", "direction": [0.3, 0.6, 0.7], "color": [1.2, 1.0, 0.9]},
    {"type": "point", "position": [1.5, 2.0, 2.5], "color": [0.8, 0.9, 1.4], "attenuation": [1.0, 0.1, 0.02]},
    {"type": "directional", "direction": [-0.7, 0.2, 0.4], "color": [0.5, 0.5, 0.5]},
]


@pytest.mark.parametrize("mesh_name", ["teapot", "icosphere3", "sheet"])
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
@pytest.mark.parametrize("samples", [1, 4])
def test_render_8bit_equals_the_float_frame_clamped(
    renderer: GLRenderer, mesh_name: str, shading: str, samples: int
) -> None:
    scene = Scene(
        output={"width": 83, "height": 61, "samples": samples},
        material={"ka": 0.2, "kd": 0.8, "ks": 0.6, "m": 20.0},
        lights=RICH_LIGHTS,  # intensities well over 1: clamp matters
        camera={"azimuth": 30.0, "elevation": 20.0},
    )
    assert plain_8bit(scene.output)
    mesh = load_builtin(mesh_name)
    fast = renderer.render_8bit(scene, mesh, shading=shading)  # type: ignore[arg-type]
    frame = renderer.render(scene, mesh, shading=shading)  # type: ignore[arg-type]
    expected = clamp_to_8bit(frame.rgb, frame.alpha, scene.output)
    assert np.array_equal(fast.rgb8, expected), f"{np.count_nonzero(fast.rgb8 != expected)} values differ"
    assert (fast.width, fast.height, fast.samples, fast.variant) == (83, 61, frame.samples, frame.variant)
    assert 0 < np.count_nonzero(expected) and np.count_nonzero(expected == 255) > 0  # lit and clamped


@settings(max_examples=15, deadline=None)
@given(
    ka=st.floats(0, 1), kd=st.floats(0, 1), ks=st.floats(0, 1), m=st.floats(0, 200),
    gain=st.floats(0.1, 4.0), side=st.integers(8, 70),
)
def test_render_8bit_equals_the_float_frame_for_any_material(
    renderer: GLRenderer, ka: float, kd: float, ks: float, m: float, gain: float, side: int
) -> None:
    scene = Scene(
        output={"width": side, "height": side + 3},
        material={"ka": ka, "kd": kd, "ks": ks, "m": m},
        lights=[{**light, "color": [c * gain for c in light["color"]]} for light in RICH_LIGHTS],
    )
    mesh = load_builtin("icosphere2")
    fast = renderer.render_8bit(scene, mesh)
    frame = renderer.render(scene, mesh)
    assert np.array_equal(fast.rgb8, clamp_to_8bit(frame.rgb, frame.alpha, scene.output))


def test_many_sizes_keep_the_read_back_buffers_bounded(renderer: GLRenderer) -> None:
    """Per-size buffers are dropped with the render targets: no growth over many sizes."""
    from app.gpu.targets import MAX_TARGETS

    mesh = load_builtin("icosphere1")
    for i in range(3 * MAX_TARGETS):
        frame = renderer.render_8bit(Scene(output={"width": 16 + i, "height": 9 + i}), mesh)
        assert frame.rgb8.shape == (9 + i, 16 + i, 3) and frame.rgb8.max() > 0
        objects = renderer.gl_objects()
        assert objects["render_targets"] <= MAX_TARGETS
        assert 0 < objects["readback_buffers"] <= 4 * MAX_TARGETS


def test_the_compute_resolve_is_the_mean_of_the_samples(renderer: GLRenderer) -> None:
    """resolve.glsl against the driver's own MSAA resolve (a framebuffer blit) of the same samples:
    equal up to the order of the additions."""
    scene = Scene(output={"width": 90, "height": 70, "samples": 4}, lights=RICH_LIGHTS)
    mesh = load_builtin("teapot")
    frame = renderer.render(scene, mesh)
    if renderer.ctx.max_samples < 4:
        pytest.skip("no 4x MSAA here")
    draw, _ = renderer.targets.get(90, 70, 4)
    blit = renderer.ctx.framebuffer([renderer.targets.float_texture(90, 70)])
    try:
        renderer.ctx.copy_framebuffer(blit, draw)
        raw = np.frombuffer(blit.read(components=4, dtype="f4"), np.float32).reshape(70, 90, 4)[::-1]
    finally:
        blit.color_attachments[0].release()
        blit.release()
    rgb, alpha = unpremultiply(raw)
    partial = (alpha > 0) & (alpha < 1)
    assert partial.sum() > 50  # edges: the samples differ there
    np.testing.assert_allclose(frame.alpha, alpha, rtol=0, atol=1e-7)
    np.testing.assert_allclose(frame.rgb, rgb, rtol=2e-6, atol=1e-7)
