"""Numerical stability at the extremes (DESIGN.md section 4), against the float64 reference.

Every case reads back the float framebuffer (before tone mapping): 100 % finite pixels, and
agreement with app/reference.py within the core's tolerance (2/255 on 99.5 % of the pixels
covered in both) wherever the reference is defined.
"""

from __future__ import annotations

import math

import numpy as np
import png as pypng
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from app.image.png import decode_png
from app.mesh import MeshError, face_normals, load_builtin, mesh_from_arrays, vertex_normals
from app.oracle import render_reference
from app.pipeline import render_png
from app.scene import DirectionalLight, Material, Output, PointLight, Scene
from app.settings import MAX_LIGHTS
from tests.imagecheck import LEVEL, compare_float

EXPONENTS = [0.0, 1e-6, 0.5, 1.0, 11.0, 128.0, 1e4, 1e6, 1e9]
SMALL = Output(width=96, height=96, samples=1)
SQUARE = mesh_from_arrays(
    np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]]),
    np.array([[0, 1, 2], [0, 2, 3]]),
    name="square",
)
FRONT = {"projection": "orthographic", "azimuth": 0.0, "elevation": 0.0}


def jittered(scene: Scene, eps: float = 1e-6) -> Scene:
    """The scene with every light moved by a relative ``eps`` (float32 is ~6e-8)."""
    rng = np.random.default_rng(0)
    lights = []
    for light in scene.lights:
        if light.type == "directional":
            moved = np.asarray(light.direction) + eps * np.linalg.norm(light.direction) * rng.normal(size=3)
            lights.append(light.model_copy(update={"direction": tuple(moved)}))
        else:
            moved = np.asarray(light.position) * (1 + eps * rng.normal(size=3)) + eps * rng.normal(size=3)
            lights.append(light.model_copy(update={"position": tuple(moved)}))
    return scene.model_copy(update={"lights": lights})


def check(
    renderer, scene: Scene, mesh, mode: str = "phong", name: str = "extreme", conditioned: bool = False, **kw
) -> dict:
    """Render on GL and in float64; all pixels finite; agreement within tolerance.

    ``conditioned``: compare only where the reference is well defined, i.e. where it does not
    itself change by more than the tolerance when the lights move by 1e-6 (the knife edges of
    the model: N.L = 0 with m = 0, a face exactly edge-on to a light, ...).
    """
    frame = renderer.render(scene, mesh, shading=mode)
    assert np.isfinite(frame.rgb).all(), f"{name}: non-finite pixels"
    assert np.isfinite(frame.alpha).all()
    ref = render_reference(scene, mesh, mode)
    assert np.isfinite(ref.rgb).all()
    if (ref.alpha > 0).sum() == 0 and (frame.alpha > 0).sum() == 0:
        return {"max": 0.0, "covered": 0}
    alpha = ref.alpha
    if conditioned:  # move the lights both ways: a knife edge flips in one of them
        for eps in (1e-6, -1e-6):
            other = render_reference(jittered(scene, eps), mesh, mode)
            alpha = alpha * (np.abs(other.rgb - ref.rgb).max(axis=2) <= kw.get("tol", 2 * LEVEL))
        if not alpha.any():  # every covered pixel is on a knife edge (e.g. a cube lit along its axes)
            return {"max": 0.0, "covered": 0}
    return compare_float(name, frame.rgb, frame.alpha, ref.rgb, alpha, **kw)


# -- the specular exponent ----------------------------------------------------------------------


@pytest.mark.parametrize("m", EXPONENTS)
@pytest.mark.parametrize("model", ["phong", "blinn"])
def test_exponent_whole_sphere(renderer, m: float, model: str) -> None:
    scene = Scene(output=SMALL, material=Material(ks=0.6, kd=0.3, m=m), specular_model=model)
    check(renderer, scene, load_builtin("icosphere4"), name=f"m{m:g}-{model}")


def zoomed_on_highlight(m: float, half_width: float, model: str = "phong") -> Scene:
    """An infinite viewer looking down -Z at a vertex of icosphere5, lit so that the highlight
    peaks exactly there (L is V mirrored about that vertex's normal: R = V and H = N there)."""
    positions, normals, _ = vertex_normals(load_builtin("icosphere5"))
    view = np.array([0.0, 0.0, 1.0])
    wanted = np.array([-0.3, 0.4, 1.0]) / np.linalg.norm([-0.3, 0.4, 1.0])
    vertex = int(np.argmax(normals @ wanted))
    n = normals[vertex]
    light = 2.0 * n * (n @ view) - view
    tan_half = math.tan(math.radians(35.0) / 2)
    target = positions[vertex]
    return Scene(
        output=Output(width=64, height=64, samples=1),
        lights=[DirectionalLight(direction=tuple(light))],
        material=Material(ka=0.0, kd=0.0, ks=1.0, m=m),
        viewer="infinite",
        specular_model=model,
        camera={
            "eye": tuple(target + 3.0 * view),
            "target": tuple(target),
            "zoom": 3.0 * tan_half / half_width,
        },
    )


@pytest.mark.parametrize(("m", "half_width"), [(1e4, 2e-2), (1e6, 2e-3), (1e9, 8e-5)])
@pytest.mark.parametrize("model", ["phong", "blinn"])
def test_huge_exponent_highlight_matches_reference_at_every_pixel(renderer, m, half_width, model) -> None:
    scene = zoomed_on_highlight(m, half_width, model)
    mesh = load_builtin("icosphere5")
    frame = renderer.render(scene, mesh, shading="phong")
    ref = render_reference(scene, mesh, "phong")
    assert ref.rgb.max() > 0.9  # the peak is in view
    assert (ref.rgb[..., 0] > 0.5).sum() >= 16  # and spans many pixels: a smooth highlight
    covered = np.ones(frame.alpha.shape)
    compare_float(f"zoom-m{m:g}-{model}", frame.rgb, covered, ref.rgb, covered, tol=3 * LEVEL, fraction=1.0)


@pytest.mark.parametrize(("m", "half_width"), [(1e6, 2e-3), (1e9, 8e-5)])
def test_naive_pow_fails_the_same_test(renderer, m: float, half_width: float) -> None:
    """pow(R.V, m) in float32: cos rounds to 1 over the whole view, a plateau instead of a peak."""
    scene = zoomed_on_highlight(m, half_width)
    mesh = load_builtin("icosphere5")
    naive = renderer.render(scene, mesh, shading="phong", naive_specular=True)
    ref = render_reference(scene, mesh, "phong")
    assert np.abs(naive.rgb - ref.rgb).max() > 0.3
    covered = np.ones(naive.alpha.shape)
    with pytest.raises(AssertionError):
        compare_float(f"naive-m{m:g}", naive.rgb, covered, ref.rgb, covered, tol=3 * LEVEL, fraction=1.0)


def test_m_zero_is_the_limit_of_small_m(renderer) -> None:
    """cos^0 = 1 where the reflection is in front of the viewer, as m -> 0+ gives."""
    mesh = load_builtin("icosphere4")
    zero = renderer.render(Scene(output=SMALL, material=Material(m=0.0, ks=0.5)), mesh).rgb
    tiny = renderer.render(Scene(output=SMALL, material=Material(m=1e-6, ks=0.5)), mesh).rgb
    np.testing.assert_allclose(zero, tiny, atol=1e-4)


# -- light and viewer geometry ------------------------------------------------------------------


def flat_scene(light, **kw) -> Scene:
    base = {
        "output": SMALL,
        "camera": FRONT,
        "lights": [light],
        "material": Material(ka=0.1, kd=0.5, ks=0.5, m=30),
    }
    base.update(kw)
    return Scene.model_validate(base)


@pytest.mark.parametrize("model", ["phong", "blinn"])
@pytest.mark.parametrize("viewer", ["local", "infinite"])
@pytest.mark.parametrize(
    "direction",
    [(0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (0.0, 1.0, 1e-7), (0.0, 1.0, 0.0), (0.3, 0.2, -1.0)],
    ids=["opposite-viewer", "along-normal", "grazing", "in-plane", "behind"],
)
def test_light_directions(renderer, direction, viewer: str, model: str) -> None:
    scene = flat_scene(DirectionalLight(direction=direction), viewer=viewer, specular_model=model)
    for mode in ("flat", "gouraud", "phong"):
        check(renderer, scene, SQUARE, mode, name=f"dir-{direction}-{viewer}-{model}-{mode}")


def test_light_along_normal_gives_full_highlight_at_huge_m(renderer) -> None:
    scene = flat_scene(
        DirectionalLight(direction=(0, 0, 1)), viewer="infinite", material=Material(ks=1, kd=0, ka=0, m=1e9)
    )
    np.testing.assert_allclose(renderer.render(scene, SQUARE).rgb[48, 48], 1.0, atol=1e-6)


def test_light_opposite_viewer_on_a_back_face_has_no_half_vector(renderer) -> None:
    """Gouraud at the silhouette can see N.L > 0 with L = -V: H = 0 must not produce NaN."""
    scene = Scene(
        output=SMALL,
        lights=[DirectionalLight(direction=(0, 0, -1))],
        specular_model="blinn",
        viewer="infinite",
        camera={"azimuth": 0.0, "elevation": 0.0},
    )
    for mode in ("gouraud", "phong"):
        check(renderer, scene, load_builtin("icosphere2"), mode, name=f"zero-half-{mode}")


@pytest.mark.parametrize(
    "eye", [(3.0, 0.0, 0.0), (3.0, 0.0, 1e-6), (0.0, 0.0, 1e-9)], ids=["in-plane", "near-plane", "on-surface"]
)
def test_viewer_on_the_surface_plane(renderer, eye) -> None:
    scene = flat_scene(
        PointLight(position=(0.3, 0.2, 0.5)), camera={"eye": eye, "target": (0.0, 0.0, 0.0), "up": (0, 1, 0)}
    )
    for mode in ("flat", "gouraud", "phong"):
        frame = renderer.render(scene, SQUARE, shading=mode)
        assert np.isfinite(frame.rgb).all()


# -- broken meshes -------------------------------------------------------------------------------


def _degenerate_mesh():
    vertices = np.array(
        [
            [0, 0, 0],
            [1, 0, 0],
            [0, 1, 0],
            [1, 1, 0],
            [2, 0, 0],
            [0, 0, 0],
            [0.5, 0.5, 0],
            [1, 1.5, 0.5],
            [0, 1.5, -0.5],
        ],
        dtype=float,
    )
    faces = np.array(
        [
            [0, 1, 2],  # ordinary
            [1, 3, 2],
            [0, 1, 4],  # zero area (collinear)
            [0, 0, 0],  # a point
            [5, 2, 8],  # duplicate vertex 5 == 0, in a face of its own
            [0, 6, 3],  # collinear through the middle
            [2, 3, 7],  # non-manifold: edge 2-3 shared by three faces
            [2, 3, 8],
        ]
    )
    return mesh_from_arrays(vertices, faces, name="degenerate")


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_degenerate_triangles_duplicates_non_manifold(renderer, mode: str) -> None:
    scene = Scene(output=SMALL, lights=[DirectionalLight(), PointLight(position=(0.2, 0.3, 0.5))])
    check(renderer, scene, _degenerate_mesh(), mode, name=f"degenerate-{mode}")


@pytest.mark.parametrize("mode", ["gouraud", "phong"])
def test_vertex_normals_that_cancel_inside_a_triangle(renderer, mode: str) -> None:
    vertices = np.array([[-1, -1, 0], [1, -1, 0], [0, 1, 0]], dtype=float)
    normals = np.array([[0, 0, 1], [0, 0, -1], [0.0, 0.0, 1.0]])
    mesh = mesh_from_arrays(vertices, np.array([[0, 1, 2]]), name="cancel", normals=normals)
    scene = flat_scene(DirectionalLight(direction=(0.2, 0.3, 1.0)))
    check(renderer, scene, mesh, mode, name=f"cancel-{mode}")


def test_flipped_winding_renders_like_the_original(renderer) -> None:
    cube = load_builtin("cube")
    faces = cube.faces.copy()
    faces[::2] = faces[::2, ::-1]  # every other triangle wound the wrong way
    flipped = mesh_from_arrays(cube.vertices, faces, name="flipped")
    scene = Scene(output=SMALL, lights=[DirectionalLight(), PointLight(position=(1.5, 1.0, 2.0))])
    original = renderer.render(scene, cube, shading="flat")
    other = renderer.render(scene, flipped, shading="flat")
    compare_float("flipped-winding", other.rgb, other.alpha, original.rgb, original.alpha)
    check(renderer, scene, flipped, "flat", name="flipped-vs-reference")


@pytest.mark.parametrize(("offset", "scale"), [(1e7, 1.0), (0.0, 1e-6), (0.0, 1e6), (1e7, 1e6)])
def test_far_and_tiny_meshes_match_the_unit_mesh(renderer, offset: float, scale: float) -> None:
    teapot = load_builtin("teapot")
    moved = mesh_from_arrays(teapot.vertices * scale + offset, teapot.faces, name="moved")
    scene = Scene(output=SMALL, lights=[DirectionalLight(), PointLight(position=(1.5, 1.0, 2.0))])
    for mode in ("flat", "gouraud", "phong"):
        a = renderer.render(scene, moved, shading=mode)
        b = renderer.render(scene, teapot, shading=mode)
        compare_float(f"moved-{offset:g}-{scale:g}-{mode}", a.rgb, a.alpha, b.rgb, b.alpha)


def test_mesh_at_one_point_is_an_error() -> None:
    with pytest.raises(MeshError):
        mesh_from_arrays(np.full((3, 3), 5.0), np.array([[0, 1, 2]]))


# -- point lights and attenuation ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("position", "attenuation"),
    [
        ((0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # on the surface, f_att -> inf clamped to 1
        ((0.0, 0.0, 1e-9), (0.0, 1.0, 0.0)),
        ((0.0, 0.0, 1e12), (1.0, 0.0, 0.0)),  # practically at infinity
        ((0.0, 0.0, 1e12), (0.0, 0.0, 1.0)),  # and attenuated to nothing (1e-24)
        ((0.3, 0.2, 0.5), (1e30, 0.0, 0.0)),  # huge coefficient
        ((0.3, 0.2, 0.5), (0.0, 0.0, 1e30)),
        ((0.3, 0.2, 0.5), (0.0, 1e-30, 0.0)),  # tiny coefficient: never divides by zero
    ],
)
def test_point_light_distance_and_attenuation(renderer, position, attenuation) -> None:
    scene = flat_scene(PointLight(position=position, attenuation=attenuation))
    for mode in ("flat", "gouraud", "phong"):
        check(renderer, scene, SQUARE, mode, name=f"point-{position}-{attenuation}-{mode}")


def test_far_point_light_equals_directional(renderer) -> None:
    far = renderer.render(flat_scene(PointLight(position=(0.0, 0.0, 1e12))), SQUARE).rgb
    directional = renderer.render(flat_scene(DirectionalLight(direction=(0.0, 0.0, 1.0))), SQUARE).rgb
    np.testing.assert_allclose(far, directional, atol=1e-5)


def test_all_zero_attenuation_is_rejected() -> None:
    with pytest.raises(ValidationError, match="attenuation"):
        PointLight(attenuation=(0.0, 0.0, 0.0))


# -- many lights and intensities above 1 --------------------------------------------------------


def _lights(count: int) -> list:
    rng = np.random.default_rng(count)
    lights: list = []
    for i in range(count):
        colour = tuple(rng.uniform(0.0, 1.0, 3))
        if i % 2:
            lights.append(
                PointLight(position=tuple(rng.uniform(-3, 3, 3)), color=colour, attenuation=(0.5, 0.2, 0.1))
            )
        else:
            lights.append(DirectionalLight(direction=tuple(rng.normal(size=3)), color=colour))
    return lights


@pytest.mark.parametrize("count", [0, 1, 8, 64, 1024])
def test_light_counts(renderer, count: int) -> None:
    size = Output(width=48, height=48, samples=1)
    scene = Scene(output=size, lights=_lights(count), material=Material(ks=0.4, m=20))
    stats = check(
        renderer,
        scene,
        load_builtin("icosphere3"),
        "phong",
        name=f"lights-{count}",
        tol=2 * LEVEL * max(1, count / 64),
    )
    assert stats["covered"] > 0


def test_more_lights_than_the_maximum_is_a_validation_error() -> None:
    with pytest.raises(ValidationError, match="lights"):
        Scene(lights=[DirectionalLight()] * (MAX_LIGHTS + 1))


@pytest.mark.parametrize(
    ("tone", "white"), [("clamp", 1.0), ("normalize", 1.0), ("log", 1.0), ("log", "max")]
)
def test_intensities_far_above_one_under_each_tone(renderer, tone: str, white) -> None:
    bright = [DirectionalLight(direction=tuple(d), color=(5.0, 5.0, 5.0)) for d in np.eye(3)]
    out = SMALL.model_copy(update={"tone": tone, "log_white": white})
    scene = Scene(output=out, lights=bright, material=Material(kd=1.0, ks=1.0))
    frame = renderer.render(scene, load_builtin("icosphere3"))
    assert frame.rgb.max() > 4.0  # really above 1 in the float buffer
    image = decode_png(render_png(renderer, scene, load_builtin("icosphere3")).png)
    assert image.max() == 255
    levels = len(np.unique(image[..., 0]))
    if tone == "normalize" or white == "max":  # the bright gradient survives instead of a flat 255
        assert levels > 50
    else:  # clamp, and log with W = 1, saturate above 1 by definition
        assert (image[frame.alpha > 0] == 255).mean() > 0.5


def test_black_material_and_normalize_on_black(renderer) -> None:
    scene = Scene(
        output=SMALL.model_copy(update={"tone": "normalize"}),
        material=Material(ka=0.0, kd=0.0, ks=0.0),
        lights=_lights(8),
    )
    frame = renderer.render(scene, load_builtin("icosphere3"))
    assert np.isfinite(frame.rgb).all() and frame.rgb.max() == 0.0 and frame.alpha.max() == 1.0
    assert decode_png(render_png(renderer, scene, load_builtin("icosphere3")).png).max() == 0


@pytest.mark.parametrize("value", [0.0, 1.0])
def test_colours_at_the_bounds(renderer, value: float) -> None:
    colour = (value, value, value)
    material = Material(ka=value, kd=value, ks=value, diffuse_color=colour, specular_color=colour)
    scene = Scene(output=SMALL, material=material, ambient=colour, lights=_lights(2))
    check(renderer, scene, load_builtin("icosphere3"), "phong", name=f"bounds-{value}")


def test_sixteen_bit_keeps_gradients_that_eight_bit_bands(renderer) -> None:
    dim = [DirectionalLight(direction=(0.0, 1.0, 0.2), color=(0.04, 0.04, 0.04))]
    out = Output(width=128, height=128, samples=1)
    scene = Scene(output=out, lights=dim, material=Material(ka=0.0, kd=1.0, ks=0.0))
    mesh = load_builtin("icosphere5")
    frame = renderer.render(scene, mesh)
    eight = decode_png(render_png(renderer, scene, mesh).png)
    scene16 = scene.model_copy(update={"output": out.model_copy(update={"bits": 16})})
    width, height, rows, _ = pypng.Reader(bytes=render_png(renderer, scene16, mesh).png).read()
    sixteen = np.array(list(rows)).reshape(height, width, 3)
    covered = frame.alpha > 0
    assert len(np.unique(eight[covered][:, 0])) <= 12  # bands
    assert len(np.unique(sixteen[covered][:, 0])) > 20 * len(np.unique(eight[covered][:, 0]))


# -- property tests ------------------------------------------------------------------------------

light_strategy = st.one_of(
    st.builds(
        DirectionalLight,
        direction=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: sum(c * c for c in v) > 1e-6),
        color=st.tuples(*[st.floats(0, 3)] * 3),
    ),
    st.builds(
        PointLight,
        position=st.tuples(*[st.floats(-4, 4)] * 3),
        color=st.tuples(*[st.floats(0, 3)] * 3),
        attenuation=st.tuples(st.floats(0.01, 10), st.floats(0, 10), st.floats(0, 10)),
    ),
)


@settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    m=st.one_of(st.just(0.0), st.floats(1e-6, 1e9)),
    ks=st.floats(0, 1),
    kd=st.floats(0, 1),
    lights=st.lists(light_strategy, max_size=4),
    mode=st.sampled_from(["flat", "gouraud", "phong"]),
    model=st.sampled_from(["phong", "blinn"]),
    viewer=st.sampled_from(["local", "infinite"]),
    mesh_name=st.sampled_from(["icosphere2", "apex", "bump", "cube"]),
)
def test_random_scenes_are_finite_and_match_reference(
    renderer, m, ks, kd, lights, mode, model, viewer, mesh_name
) -> None:
    scene = Scene(
        output=Output(width=40, height=40, samples=1),
        material=Material(m=m, ks=ks, kd=kd),
        lights=lights,
        specular_model=model,
        viewer=viewer,
    )
    result = check(renderer, scene, load_builtin(mesh_name), mode, name="property", conditioned=True,
                   fraction=0.99)
    assume(result["covered"] > 0)  # nothing well defined to compare: not a valid example


@settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    points=st.lists(st.tuples(*[st.floats(-1e3, 1e3)] * 3), min_size=3, max_size=8),
    data=st.data(),
)
def test_random_meshes_never_give_nan(renderer, points, data) -> None:
    count = len(points)
    index = st.integers(0, count - 1)
    faces = data.draw(st.lists(st.tuples(index, index, index), min_size=1, max_size=8))
    try:
        mesh = mesh_from_arrays(np.array(points), np.array(faces), name="random")
    except MeshError:
        return  # e.g. all vertices at one point: a clear error is the right outcome
    scene = Scene(output=Output(width=24, height=24, samples=1), lights=[DirectionalLight(), PointLight()])
    for mode in ("flat", "gouraud", "phong"):
        frame = renderer.render(scene, mesh, shading=mode)
        assert np.isfinite(frame.rgb).all()


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_fin_whose_vertex_normals_cancel(renderer, mode: str) -> None:
    """One triangle in both windings: at every vertex the face normals sum to zero."""
    vertices = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.2]])
    mesh = mesh_from_arrays(vertices, np.array([[0, 1, 2], [0, 2, 1]]), name="fin")
    scene = Scene(output=SMALL, lights=[DirectionalLight(direction=(0.2, 0.3, 1.0)), PointLight()])
    check(renderer, scene, mesh, mode, name=f"fin-{mode}")


def test_degenerate_faces_have_finite_zero_normals() -> None:
    mesh = _degenerate_mesh()
    normals, areas = face_normals(mesh.vertices, mesh.faces)
    assert np.isfinite(normals).all() and np.isfinite(areas).all()
    degenerate = areas == 0
    assert degenerate.sum() == 3
    np.testing.assert_array_equal(normals[degenerate], 0.0)
    np.testing.assert_allclose(np.linalg.norm(normals[~degenerate], axis=1), 1.0)


@pytest.mark.parametrize("mode", ["gouraud", "flat"])
def test_point_light_exactly_at_a_vertex(renderer, mode: str) -> None:
    """Gouraud lights the vertex itself (and flat the centroid): there L = 0 exactly."""
    light = SQUARE.vertices[0] if mode == "gouraud" else SQUARE.vertices[SQUARE.faces[0]].mean(axis=0)
    scene = flat_scene(PointLight(position=tuple(light), attenuation=(0.0, 1.0, 0.0)))
    check(renderer, scene, SQUARE, mode, name=f"light-at-vertex-{mode}")
