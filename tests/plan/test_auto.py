"""shading: "auto" (app/auto.py) against the truth, on meshes that did not build its table.

The table was measured on the built-in icospheres 0-6; the meshes here are UV spheres, the teapot
and a Gaussian height field. Truth: the analytic sphere for spheres; for the others the same
surface tessellated finely (teapot: 40 instead of 10 quads per patch side; bump: 192 instead of 24
cells), Phong-shaded by the float64 reference. Error: RMSE in 8-bit levels over the pixels inside
both silhouettes, 1 px away from them and from occluding contours (app.bench._common).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from app.bench._common import interior_mask, shading_errors
from app.mesh import Mesh, load_builtin, mesh_from_arrays
from app.oracle import analytic_sphere, render_reference
from app.pipeline import render_png
from app.plan import auto as auto_shading
from app.plan import build_plan
from app.plan.auto import MODES
from app.plan.auto_table import load_table, safety
from app.scene import DirectionalLight, Material, Output, PointLight, Scene

OUT = Output(width=256, height=256, samples=1)


def choose(scene: Scene, mesh: Mesh) -> tuple[str, str]:
    """The mode and reason the frame plan picks."""
    plan = build_plan(scene, mesh)
    return plan.shading, plan.reason


def predict(scene: Scene, mesh: Mesh):
    """auto's prediction, with the view and lighting the plan resolves."""
    plan = build_plan(scene, mesh, shading="phong")
    return auto_shading.predict(scene, mesh, plan.view, plan.lighting)


def uv_sphere(count: int) -> Mesh:
    import trimesh

    s = trimesh.creation.uv_sphere(radius=1.0, count=[count, count])
    return mesh_from_arrays(s.vertices, s.faces, name=f"uv{count}")


def bump(cells: int) -> Mesh:
    x, z = np.meshgrid(np.linspace(-1, 1, cells + 1), np.linspace(-1, 1, cells + 1), indexing="ij")
    v = np.c_[x.ravel(), 0.6 * np.exp(-(x**2 + z**2).ravel() / 0.18), z.ravel()]
    i, j = np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij")
    a = (i * (cells + 1) + j).ravel()
    f = np.r_[np.c_[a, a + 1, a + cells + 1], np.c_[a + cells + 1, a + 1, a + cells + 2]]
    return mesh_from_arrays(v, f, name=f"bump{cells}")


@functools.cache
def case_mesh(name: str) -> tuple[Mesh, Mesh | None]:
    """(mesh, fine mesh for the truth; None: the analytic sphere)."""
    if name.startswith("uv"):
        return uv_sphere(int(name[2:])), None
    if name == "teapot":
        from app.bench.accuracy import fine_teapot

        return load_builtin("teapot"), fine_teapot(40)
    if name == "bump":
        return bump(24), bump(192)
    raise KeyError(name)


def truth(scene: Scene, fine: Mesh | None):
    return analytic_sphere(scene) if fine is None else render_reference(scene, fine, "phong")


def actual_error(renderer, scene: Scene, mesh: Mesh, mode: str, ref) -> float:
    frame = renderer.render(scene, mesh, shading=mode)
    rmse, _ = shading_errors(frame.rgb, ref.rgb, interior_mask(frame.alpha, ref.alpha, ref.depth))
    return rmse


def auto(**fields) -> Scene:
    return Scene.model_validate({"output": OUT.model_dump(), "shading": "auto", **fields})


# -- the three required picks -----------------------------------------------------------------


def test_cube_under_directional_lights_infinite_viewer_no_specular_is_flat(renderer) -> None:
    cube = load_builtin("cube")  # 8 shared vertices: smoothed vertex normals, but flat faces
    scene = auto(
        viewer="infinite",
        material={"ks": 0.0},
        lights=[
            DirectionalLight(direction=(-0.4, 0.6, 0.7)),
            DirectionalLight(direction=(0.6, 0.2, 0.5), color=(0.4, 0.4, 0.4)),
        ],
        error_budget=0.5,
    )
    mode, reason = choose(scene, cube)
    assert mode == "flat", reason
    # a polyhedron lit by constant L is exactly flat-shaded: the reference's flat image is the truth
    ref = render_reference(scene, cube, "flat")
    assert actual_error(renderer, scene, cube, "flat", ref) <= 0.5


def test_dull_finely_tessellated_sphere_is_gouraud(renderer) -> None:
    mesh = uv_sphere(64)
    scene = auto(material={"ks": 0.05, "m": 4.0}, error_budget=1.0)
    mode, reason = choose(scene, mesh)
    assert mode == "gouraud", reason
    ref = analytic_sphere(scene)
    assert actual_error(renderer, scene, mesh, "gouraud", ref) <= 1.0
    assert actual_error(renderer, scene, mesh, "flat", ref) > 1.0  # the cheaper mode would not do


@pytest.mark.parametrize("budget", [1.0, 8.0])
def test_shiny_coarse_sphere_is_phong(renderer, budget: float) -> None:
    mesh = uv_sphere(16)
    scene = auto(material={"ks": 0.8, "m": 100.0}, error_budget=budget)
    mode, reason = choose(scene, mesh)
    assert mode == "phong", reason
    ref = analytic_sphere(scene)
    errors = {m: actual_error(renderer, scene, mesh, m, ref) for m in MODES}
    assert errors["phong"] == min(errors.values())
    assert min(errors["flat"], errors["gouraud"]) > 5 * errors["phong"]  # the highlight needs Phong
    if budget == 8.0:
        assert "cheapest mode predicted within" in reason and errors["phong"] <= budget
    else:
        assert "no mode predicted within" in reason


# -- the budget holds on unseen meshes --------------------------------------------------------

SCENES = {
    "default": {},
    "shiny": {"material": {"ks": 0.8, "m": 100.0}},
    "point": {"lights": [PointLight(position=(1.5, 1.5, 2.0))], "material": {"ks": 0.3, "m": 30.0}},
    "blinn2": {
        "specular_model": "blinn",
        "material": {"m": 60.0},
        "lights": [
            DirectionalLight(direction=(0.2, 0.5, 0.8), color=(0.6, 0.6, 0.6)),
            DirectionalLight(direction=(-0.8, 0.2, 0.3), color=(0.5, 0.4, 0.3)),
        ],
    },
}
BUDGETS = (1.0, 2.0, 4.0, 8.0, 16.0)
_cheap_picks: list[str] = []


@pytest.mark.parametrize("scene_name", list(SCENES))
@pytest.mark.parametrize("mesh_name", ["uv24", "uv48", "teapot", "bump"])
def test_auto_meets_its_budget_against_the_truth(renderer, mesh_name: str, scene_name: str) -> None:
    mesh, fine = case_mesh(mesh_name)
    base = auto(**SCENES[scene_name])
    ref = truth(base, fine)
    errors: dict[str, float] = {}
    for budget in BUDGETS:
        scene = base.model_copy(update={"error_budget": budget})
        mode, reason = choose(scene, mesh)
        predicted = predict(scene, mesh).rmse[mode]
        if mode not in errors:
            errors[mode] = actual_error(renderer, scene, mesh, mode, ref)
        if safety(mode) * predicted <= budget:  # auto claims the budget: it must hold
            assert errors[mode] <= budget, f"{mesh_name}/{scene_name}: {reason}; actual {errors[mode]:.2f}"
            if mode != "phong":
                _cheap_picks.append(f"{mesh_name}/{scene_name}/{budget}:{mode}")
        else:  # no mode claimed: auto falls back to phong, the most accurate mode here
            assert mode == "phong", reason


def test_cheaper_modes_were_picked_in_the_budget_cases() -> None:
    """Guard against a trivially safe auto (always phong): the sweep above chose flat or Gouraud."""
    if not _cheap_picks:
        pytest.skip("run together with test_auto_meets_its_budget_against_the_truth")
    modes = {pick.rsplit(":", 1)[1] for pick in _cheap_picks}
    assert modes == {"flat", "gouraud"}


# -- the rest of the contract -----------------------------------------------------------------


def test_explicit_modes_are_returned_as_requested() -> None:
    for mode in MODES:
        assert choose(Scene(shading=mode), load_builtin("teapot")) == (mode, "requested")


def test_ambient_only_and_out_of_view_are_flat() -> None:
    mesh = uv_sphere(24)
    assert choose(auto(lights=[]), mesh)[0] == "flat"
    behind = auto(camera={"eye": (0.0, 0.0, 5.0), "target": (0.0, 0.0, 10.0)})
    mode, reason = choose(behind, mesh)
    assert (mode, reason) == ("flat", "auto: flat, the mesh is not in view")


def test_crease_angle_removes_the_smoothing_error() -> None:
    cube = load_builtin("cube")
    smooth = predict(auto(normals={"crease_angle": None}), cube)  # the lecture's average
    creased = predict(auto(normals={"crease_angle": 30.0}), cube)
    assert smooth.theta_err > 30.0 and creased.theta_err == pytest.approx(0.0, abs=1e-6)
    assert creased.rmse["phong"] < 0.5 * smooth.rmse["phong"]


def test_pipeline_reports_the_choice(renderer) -> None:
    scene = auto(material={"ks": 0.05, "m": 4.0})
    result = render_png(renderer, scene, uv_sphere(64))
    assert result.shading == "gouraud"
    assert result.reason.startswith("auto: gouraud") and "predicted" in result.reason


def test_shipped_table_is_consistent() -> None:
    table = load_table()
    theta, angles = np.asarray(table["theta"]), np.asarray(table["light_angle"])
    assert theta[0] == 0.0 and np.all(np.diff(theta) > 0) and np.all(np.diff(angles) > 0)
    for mode in MODES:
        assert np.asarray(table["diffuse"][mode]).shape == (len(angles), len(theta))
        assert np.asarray(table["specular"][mode]).shape == (len(angles), len(theta), len(table["m"]))
        assert table["safety"][mode] >= 1.25
    front = np.asarray(table["diffuse"]["flat"])[0]
    assert np.all(np.diff(front) > 0)  # flat shading error grows with the normal turn
    # the error depends on the normal turn, not on the image size (so triangle px is not a key)
    by = {(r["size"], r["term"], r["level"], r["mode"]): r["rmse"] for r in table["size_check"]}
    for (size, term, level, mode), value in by.items():
        if size != table["size"] and value > 0.5:
            assert value == pytest.approx(by[(table["size"], term, level, mode)], rel=0.1)


def test_material_scales_the_prediction() -> None:
    mesh = uv_sphere(24)
    dim = predict(auto(material=Material(kd=0.35, ks=0.0)), mesh).rmse["flat"]
    bright = predict(auto(material=Material(kd=0.7, ks=0.0)), mesh).rmse["flat"]
    assert bright == pytest.approx(2.0 * dim, rel=1e-6)
