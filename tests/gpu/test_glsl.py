"""The shaders' numerics on exact inputs: a compute program runs the real lighting.glsl
(``shading_normal`` + ``illuminate``) on chosen points and normals, compared with the float64
``app.reference.illuminate`` on the same inputs. This reaches cases that rasterisation only hits
by chance: a zero half-vector, a light or the eye exactly on the point, normals that cancel.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.mesh import load_builtin
from app.oracle import illuminate
from app.plan import make_view, resolve_lighting
from app.scene import DirectionalLight, Material, PointLight, Scene

SPHERE = load_builtin("icosphere3")


def reference(scene: Scene, P: np.ndarray, N: np.ndarray) -> np.ndarray:
    view = make_view(scene.camera, scene.output.width, scene.output.height)
    return illuminate(resolve_lighting(scene, view, np.zeros(3), 1.0), P, N)


def test_zero_half_vector_is_finite(renderer) -> None:
    """L = -V exactly, with N.L > 0 (a back-facing normal seen at a silhouette)."""
    scene = Scene(
        lights=[DirectionalLight(direction=(0, 0, -1))],
        specular_model="blinn",
        viewer="infinite",
        camera={"azimuth": 0.0, "elevation": 0.0},
    )
    N = np.array([[0.0, 0.0, -1.0]])
    out = renderer.evaluate(scene, SPHERE, np.zeros((1, 3)), N)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out, reference(scene, np.zeros((1, 3)), N), atol=1e-6)


@pytest.mark.parametrize("model", ["phong", "blinn"])
def test_point_light_exactly_at_the_point(renderer, model: str) -> None:
    P = np.array([[0.25, 0.5, 0.75]])
    scene = Scene(lights=[PointLight(position=tuple(P[0]), attenuation=(0, 0, 1))], specular_model=model)
    N = np.array([[0.0, 1.0, 0.0]])
    out = renderer.evaluate(scene, SPHERE, P, N)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out, reference(scene, P, N), atol=1e-5)


def test_eye_exactly_at_the_point(renderer) -> None:
    scene = Scene(camera={"eye": (0.0, 0.0, 3.0)}, viewer="local")
    P = np.array([[0.0, 0.0, 3.0]])
    N = np.array([[0.0, 0.6, 0.8]])
    out = renderer.evaluate(scene, SPHERE, P, N)
    assert np.isfinite(out).all()
    np.testing.assert_allclose(out, reference(scene, P, N), atol=1e-5)


def test_cancelled_normal_falls_back_to_the_face_normal(renderer) -> None:
    scene = Scene(lights=[DirectionalLight(direction=(0, 0, 1))], material=Material(ks=0.0))
    geometric = np.array([[0.0, 0.0, 2.0]])
    out = renderer.evaluate(scene, SPHERE, np.zeros((1, 3)), np.zeros((1, 3)), geometric=geometric)
    np.testing.assert_allclose(
        out, reference(scene, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]])), atol=1e-6
    )


def test_back_face_turns_the_normal_towards_the_viewer(renderer) -> None:
    scene = Scene(lights=[DirectionalLight(direction=(0, 0, 1))], material=Material(ks=0.0))
    N = np.array([[0.0, 0.0, -1.0]])
    out = renderer.evaluate(scene, SPHERE, np.zeros((1, 3)), N, front=np.array([False]))
    np.testing.assert_allclose(out, reference(scene, np.zeros((1, 3)), -N), atol=1e-6)


@pytest.mark.parametrize("m", [1e4, 1e6, 1e9])
@pytest.mark.parametrize("model", ["phong", "blinn"])
def test_highlight_profile_at_huge_exponent(renderer, m: float, model: str) -> None:
    """Normals tilted by 0..4/sqrt(m) from the peak: float32 GLSL follows cos^m smoothly."""
    scene = Scene(
        lights=[DirectionalLight(direction=(0, 0, 1))],
        material=Material(ka=0.0, kd=0.0, ks=1.0, m=m),
        viewer="infinite",
        specular_model=model,
        camera={"azimuth": 0.0, "elevation": 0.0},
    )
    theta = np.linspace(0.0, 4.0 / np.sqrt(m), 200)
    N = np.c_[np.sin(theta), np.zeros_like(theta), np.cos(theta)]
    P = np.zeros_like(N)
    expected = reference(scene, P, N)
    stable = renderer.evaluate(scene, SPHERE, P, N)
    np.testing.assert_allclose(stable, expected, atol=3e-3)
    naive = renderer.evaluate(scene, SPHERE, P, N, naive_specular=True)
    if m >= 1e6:  # pow(cos, m) in float32: cos rounds to 1, then jumps
        assert np.abs(naive - expected).max() > 0.05  # while the stable form stays within 3e-3


def test_random_inputs_match_the_reference(renderer) -> None:
    rng = np.random.default_rng(7)
    lights = [DirectionalLight(direction=tuple(rng.normal(size=3))) for _ in range(3)]
    lights += [
        PointLight(position=tuple(rng.uniform(-2, 2, 3)), attenuation=(0.5, 0.3, 0.2)) for _ in range(3)
    ]
    for model in ("phong", "blinn"):
        for m in (0.0, 0.5, 11.0, 300.0):
            scene = Scene(lights=lights, specular_model=model, material=Material(ks=0.6, m=m))
            P = rng.uniform(-1, 1, (500, 3))
            N = rng.normal(size=(500, 3))
            N /= np.linalg.norm(N, axis=1, keepdims=True)
            np.testing.assert_allclose(
                renderer.evaluate(scene, SPHERE, P, N), reference(scene, P, N), atol=2e-4
            )
