"""The linear crease computation (app/mesh/crease.py, issue 21) against the pairwise one it
replaced (tests/mesh/crease_reference.py), its cost around a cone's apex, its memory, and the
"drawn as its faces" rule.

Equality with the reference: the same fan rule, so every corner gets the same position (exactly)
and the same normal within 1e-9 (the sums are added in another order), and the meshes have the
same vertex count; the one intended difference is a mesh at which at least FACES_SHARE of the
edges between two faces are creases (and of the corners at vertices that need splitting): it is
drawn as its faces, each corner with its face's normal (a degenerate face's corner keeps the
smooth normal). Random meshes (hypothesis) include the degenerate cases the crease tests have:
repeated indices, collinear and zero-area faces, opposite (cancelling) pairs, unreferenced vertices.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from app.common.errors import MeshError
from app.mesh import Mesh, load_builtin, load_mesh, mesh_from_arrays
from app.mesh.crease import (
    FACES_SHARE,
    HEAVY_CORNERS,
    MAX_BUCKETS,
    crease_edge_share,
    drawn_as_faces,
    fan_normals,
)
from app.mesh.normals import corner_data, face_normals, vertex_normals
from app.plan import build_plan
from app.scene import Normals, Scene
from tests.gpu.test_crease_images import cube_triangles, nut_triangles, stl_bytes
from tests.mesh.crease_reference import reference_vertex_normals

ANGLES = [0.0, 1.0, 10.0, 30.0, 43.0, 45.0, 60.0, 89.0, 90.0, 120.0, 179.0]
NORMAL_ATOL = 1e-9  # same rule, sums in another order
BYTES_PER_TRIANGLE = 450  # peak traced bytes of vertex_normals with a crease, per triangle (measured 298-397)
SCAN_TEMPORARIES = 8 << 20  # bytes: the chunked scan's temporaries, whatever the mesh (about 5 MB)


def per_corner(result: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    positions, normals, faces = result
    return positions[faces], normals[faces]


def assert_same_rule(mesh: Mesh, weighting: str, crease: float) -> None:
    """vertex_normals with a crease equals the reference, or is the mesh drawn as its faces."""
    new = vertex_normals(mesh, weighting, crease, recompute=True)
    old = reference_vertex_normals(mesh, weighting, crease)
    positions, normals = per_corner(new)
    assert_allclose(positions, mesh.vertices[mesh.faces], atol=0)
    assert np.isfinite(normals).all()
    assert_allclose(np.linalg.norm(normals, axis=2), 1.0, atol=1e-12)
    corners = corner_data(mesh, weighting)
    if drawn_as_faces(new[0], new[2]) and not drawn_as_faces(old[0], old[2]):
        cos_t = math.cos(math.radians(crease))
        assert crease_edge_share(mesh.faces, corners.face_normal, corners.good, cos_t) >= FACES_SHARE
        expected = np.where(corners.good[:, None], corners.face_normal, corners.smooth[corners.vertex])
        assert_allclose(normals.reshape(-1, 3), expected, atol=0)
        return
    assert_allclose(normals, per_corner(old)[1], atol=NORMAL_ATOL)
    assert len(new[0]) == len(old[0])


# -- random meshes ------------------------------------------------------------------------------


def noisy_sphere(level: int, noise: float, seed: int = 21) -> Mesh:
    """An icosphere with each vertex moved along its normal by Gaussian noise of ``noise`` mean
    edge lengths (bench/peers/_common.py's displace, which makes issue 21's big meshes)."""
    sphere = load_builtin(f"icosphere{level}")
    v, f = sphere.vertices, sphere.faces
    edge = float(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean())
    moved = v * (1.0 + np.random.default_rng(seed).normal(0.0, noise * edge, len(v)))[:, None]
    return mesh_from_arrays(moved, f)

coordinate = st.sampled_from([0.0, 1.0, -1.0, 0.5, 2.0, 1e-3]) | st.floats(-4, 4, allow_nan=False)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    vertices=st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=3, max_size=9),
    faces=st.lists(st.tuples(*[st.integers(0, 8)] * 3), min_size=1, max_size=24),
    weighting=st.sampled_from(["mean", "area", "angle"]),
    crease=st.sampled_from(ANGLES),
)
def test_random_arrays_match_the_pairwise_method(vertices, faces, weighting, crease):
    v = np.array(vertices, float)
    f = np.array(faces, dtype=np.int64) % len(v)  # repeated indices, degenerate faces included
    try:
        mesh = mesh_from_arrays(v, f)
    except MeshError:  # zero size: refused before any normal is computed (test_meshes covers it)
        assume(False)
        raise
    assert_same_rule(mesh, weighting, crease)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    level=st.integers(0, 2),
    noise=st.sampled_from([0.0, 0.05, 0.2, 1.0, 5.0]),
    seed=st.integers(0, 2**16),
    weighting=st.sampled_from(["mean", "area", "angle"]),
    crease=st.sampled_from(ANGLES),
)
def test_noisy_spheres_match_the_pairwise_method(level, noise, seed, weighting, crease):
    """Closed meshes with real fans (0.2: scan-like; 5: about every other edge a crease)."""
    assert_same_rule(noisy_sphere(level, noise, seed), weighting, crease)


def test_degenerate_and_crease_test_meshes_match_the_pairwise_method():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 3, 3], [4, 4, 4], [5, 5, 5]], float)
    f = np.array([[0, 1, 2], [0, 2, 1], [3, 4, 5], [0, 0, 1]])  # opposite pair, collinear, repeated
    nut, _ = nut_triangles()
    meshes = [mesh_from_arrays(v, f), load_builtin("cube"), load_builtin("apex"), load_builtin("icosphere1"),
              load_mesh(stl_bytes(cube_triangles()), "stl"), load_mesh(stl_bytes(nut), "stl")]
    for mesh in meshes:
        for weighting in ("mean", "area", "angle"):
            for crease in ANGLES:
                assert_same_rule(mesh, weighting, crease)


# -- a cone's apex: linear cost, bounded error ----------------------------------------------------


def cone(k: int, wave: float = 0.3) -> Mesh:
    """k faces around one apex over a wavy rim: k distinct face normals at the apex."""
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    rim = np.column_stack([np.cos(a), np.sin(a), wave * np.sin(7 * a)])
    faces = np.column_stack([np.zeros(k, int), 1 + np.arange(k), 1 + (np.arange(k) + 1) % k])
    return mesh_from_arrays(np.vstack([[0.0, 0.0, 1.0], rim]), faces)


def pair_tests(mesh: Mesh, crease: float) -> int:
    corners = corner_data(mesh, "mean")
    everything = np.arange(len(corners.vertex))
    cos_t = math.cos(math.radians(crease))
    c = corners
    *_, tests = fan_normals(c.vertex, c.face_normal, c.weight, c.smooth, cos_t, everything)
    return tests


def test_cone_apex_cost_is_linear_in_its_faces():
    """Pair tests at 10,000 and 20,000 apex faces: the apex is bucketed to at most MAX_BUCKETS
    units, so it costs at most MAX_BUCKETS^2/2 tests whatever k; the rim vertices (2 faces each)
    one test each. Doubling the faces may at most double the tests (+10 %), and no corner costs
    more than MAX_BUCKETS^2 / (2 HEAVY_CORNERS) tests."""
    small, big = pair_tests(cone(10_000), 20.0), pair_tests(cone(20_000), 20.0)
    assert big <= 2.2 * small
    for k, tests in ((10_000, small), (20_000, big)):
        assert tests <= MAX_BUCKETS**2 // 2 + k
        assert tests <= 3 * k * MAX_BUCKETS**2 / (2 * HEAVY_CORNERS)
    naive = 20_000 * 19_999 // 2  # what the pairwise rule without buckets would test at the apex
    assert big < naive / 100


def exact_apex_normals(mesh: Mesh, crease: float) -> np.ndarray:
    """The fan rule at the apex by brute force (k x k dot products, no buckets)."""
    fn, _ = face_normals(mesh.vertices, mesh.faces)
    close = fn @ fn.T >= math.cos(math.radians(crease)) - 1e-12
    s = close.astype(float) @ fn
    return s / np.linalg.norm(s, axis=1)[:, None]


def apex_error(result: tuple[np.ndarray, np.ndarray, np.ndarray], exact: np.ndarray) -> np.ndarray:
    """Angle (degrees) between each apex corner's normal and the exact fan rule's."""
    _, normals, faces = result
    return np.degrees(np.arccos(np.clip(np.sum(normals[faces[:, 0]] * exact, axis=1), -1.0, 1.0)))


@pytest.mark.parametrize("crease", [5.0, 20.0, 43.0])
def test_bucketed_apex_is_no_worse_than_the_pairwise_method(crease):
    """2,000 distinct normals at one vertex (> HEAVY_CORNERS): bucketed to <= MAX_BUCKETS units,
    as the pairwise method bucketed them (to <= 1,024): against the exact fan rule (brute force)
    the error is no worse than the pairwise method's (0.5 degree margin; both measured: median
    2.1-3.8, max 14-21.5 degrees on this wavy cone, where the face normals turn by 1.3 degrees
    from one face to the next)."""
    mesh = cone(2000)
    exact = exact_apex_normals(mesh, crease)
    new = apex_error(vertex_normals(mesh, "mean", crease, recompute=True), exact)
    old = apex_error(reference_vertex_normals(mesh, "mean", crease), exact)
    assert np.median(new) <= np.median(old) + 0.5 and new.max() <= old.max() + 0.5
    assert np.median(new) <= 4.0
    assert len(np.unique(vertex_normals(mesh, "mean", crease, recompute=True)[2][:, 0])) <= MAX_BUCKETS


# -- memory and the faces rule --------------------------------------------------------------------


@pytest.mark.parametrize("noise", [0.2, 5.0])
def test_peak_bytes_per_triangle(noise):
    """Peak traced allocation of vertex_normals with the default crease on 81,920 triangles,
    per triangle once the scan's fixed temporaries are taken off (docs/performance.md states
    the stages; the output itself is 78-119 bytes per triangle)."""
    mesh = noisy_sphere(6, noise)
    tracemalloc.start()
    try:
        vertex_normals(mesh, "mean", 43.0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak <= BYTES_PER_TRIANGLE * mesh.triangle_count + SCAN_TEMPORARIES


def test_nearly_every_edge_a_crease_is_drawn_as_faces():
    mesh = load_builtin("icosphere2")  # every dihedral angle is above 1 degree
    positions, normals, faces = vertex_normals(mesh, "mean", 1.0)
    assert drawn_as_faces(positions, faces) and len(positions) == 3 * mesh.triangle_count
    fn, _ = face_normals(mesh.vertices, mesh.faces)
    assert_allclose(normals[faces], np.repeat(fn[:, None, :], 3, axis=1), atol=0)
    cube = vertex_normals(load_builtin("cube"), "mean", 30.0)  # 12 of 18 edges: split, not faces
    assert len(cube[0]) == 24 and not drawn_as_faces(cube[0], cube[2])


def test_auto_says_the_mesh_is_drawn_as_faces():
    mesh = load_builtin("icosphere2")
    faces_scene = Scene(shading="auto", normals=Normals(crease_angle=1.0))
    plan = build_plan(faces_scene, mesh)
    assert "drawn as its faces" in plan.reason
    smooth_plan = build_plan(Scene(shading="auto", normals=Normals(crease_angle=43.0)), mesh)
    assert "drawn as its faces" not in smooth_plan.reason
