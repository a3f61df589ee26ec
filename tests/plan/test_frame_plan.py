"""One FramePlan per render: view, lighting and vertex normals are resolved once, and the GPU and
the oracle draw the same plan."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
import trimesh

from app import pipeline
from app.mesh import mesh_from_arrays
from app.mesh import normals as normals_module
from app.oracle import reference_image
from app.plan import build_plan
from app.plan import frame_plan as frame_plan_module
from app.scene import Scene


def _fresh_mesh(seed: int):
    """A mesh no cache has seen (its content hash is new)."""
    sphere = trimesh.creation.icosphere(subdivisions=3)
    vertices = sphere.vertices * (1.0 + 1e-9 * seed)
    return mesh_from_arrays(vertices, sphere.faces, name=f"fresh{seed}")


@pytest.fixture
def counted(monkeypatch):
    calls: Counter[str] = Counter()

    def counting(name, function):
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return function(*args, **kwargs)

        return wrapper

    monkeypatch.setattr(frame_plan_module, "make_view", counting("view", frame_plan_module.make_view))
    monkeypatch.setattr(
        frame_plan_module, "resolve_lighting", counting("lighting", frame_plan_module.resolve_lighting)
    )
    # every computation of vertex normals weights the faces' corners once, whoever calls it
    weights = counting("normals", normals_module._corner_weights)
    monkeypatch.setattr(normals_module, "_corner_weights", weights)
    return calls


@pytest.mark.parametrize("budget", [0.01, 50.0])  # auto chooses phong (tight) and flat (loose)
def test_auto_render_resolves_view_lighting_and_normals_once(renderer, counted, budget: float) -> None:
    mesh = _fresh_mesh(int(budget * 100))
    scene = Scene(shading="auto", error_budget=budget, normals={"weighting": "angle"})
    result = pipeline.render_png(renderer, scene, mesh)
    assert result.reason.startswith("auto: ")
    assert dict(counted) == {"view": 1, "lighting": 1, "normals": 1}
    pipeline.render_png(renderer, scene, mesh)  # the same scene and mesh again: the same plan
    assert dict(counted) == {"view": 1, "lighting": 1, "normals": 1}
    again = Scene.model_validate(scene.model_dump())  # an equal scene: planned, normals cached
    assert again == scene and again is not scene
    pipeline.render_png(renderer, again, mesh)
    assert dict(counted) == {"view": 2, "lighting": 2, "normals": 1}


def test_auto_is_chosen_in_the_plan_only(renderer) -> None:
    mesh = _fresh_mesh(7)
    plan = build_plan(Scene(shading="auto", error_budget=50.0), mesh)
    assert plan.shading == "flat" and plan.reason.startswith("auto: flat")
    assert plan.variant.shading == "flat" and plan.vertex_data.kind == "flat"
    frame = renderer.frame(plan, mesh)
    assert frame.shading == "flat" and frame.variant == plan.variant


def test_gpu_and_oracle_draw_the_same_plan(renderer) -> None:
    mesh = _fresh_mesh(8)
    plan = build_plan(Scene(shading="gouraud", output={"width": 96, "height": 96, "samples": 1}), mesh,
                      readback="float")
    frame = renderer.frame(plan, mesh)
    truth = reference_image(plan, mesh)
    covered = (frame.alpha > 0) & (truth.alpha > 0)
    assert covered.mean() > 0.3
    error = np.abs(np.clip(frame.rgb[covered], 0, 1) - np.clip(truth.rgb[covered], 0, 1)) * 255
    assert np.quantile(error, 0.995) <= 2.0  # the reference tolerance: 2 levels on 99.5 % of pixels


def test_the_plan_reports_what_the_image_reports(renderer) -> None:
    mesh = _fresh_mesh(9)
    scene = Scene(material={"ks": 0.0})
    plan = build_plan(scene, mesh)
    result = pipeline.render_png(renderer, scene, mesh)
    assert (result.shading, result.variant, result.precision) == (plan.shading, plan.label, plan.precision)
    assert "nospec" in result.variant and (plan.precision, plan.readback) == ("unorm8", "bytes")
