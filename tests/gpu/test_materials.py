"""Per-part materials (DESIGN.md §3, "Materials from the file"): one draw with a material table
and per-vertex part rows and colours, in every mode, against the float64 oracle (2/255 on 99.5 %
of covered pixels); each part shows its own colour; ``material.source: "scene"`` and per-part
overrides; a mesh without a table pays nothing."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from app import pipeline
from app.mesh import FileMaterial, Mesh, mesh_from_arrays
from app.oracle import render_reference
from app.plan import build_plan
from app.scene import DirectionalLight, Output, PointLight, Scene
from tests.imagecheck import compare_float

MODES = ["flat", "gouraud", "phong"]
OUT = Output(width=192, height=192, samples=1)
RED, BLUE = (0.9, 0.1, 0.05), (0.1, 0.2, 0.9)
LIGHTS = [
    DirectionalLight(direction=(-0.5, 0.7, 0.6), color=(0.8, 0.8, 0.8)),
    PointLight(position=(1.2, 0.8, 1.6), color=(0.5, 0.5, 0.6), attenuation=(0.5, 0.3, 0.1)),
]


def _sphere() -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=3)


def two_parts(shiny_blue: bool = True) -> Mesh:
    """A sphere whose left half (x < 0) is a matte red part and right half a shiny blue one."""
    sphere = _sphere()
    left = sphere.triangles_center[:, 0] < 0
    parts = (
        FileMaterial("red", diffuse_color=RED, ks=0.0),
        FileMaterial("blue", diffuse_color=BLUE, ks=0.6 if shiny_blue else 0.0, m=40.0),
    )
    return mesh_from_arrays(sphere.vertices, sphere.faces, name="two-parts", parts=parts,
                            face_parts=np.where(left, 0, 1))


def vertex_colored() -> Mesh:
    """Per-vertex colours (a smooth gradient over the sphere), as a PLY or glTF COLOR_0 gives them."""
    sphere = _sphere()
    rgb = 0.5 + 0.5 * sphere.vertices  # (V, 3) in [0, 1]
    corner = rgb[sphere.faces].astype(np.float32)
    return mesh_from_arrays(sphere.vertices, sphere.faces, name="colored", parts=(FileMaterial("colors"),),
                            face_parts=np.zeros(len(sphere.faces)), corner_colors=corner)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("make", [two_parts, vertex_colored])
def test_per_part_materials_match_the_oracle(renderer, make, mode: str) -> None:
    mesh = make()
    scene = Scene(output=OUT, lights=LIGHTS, camera={"azimuth": 10.0, "elevation": 20.0})
    plan = build_plan(scene, mesh, shading=mode, readback="float")
    assert plan.variant.materials and "parts" in plan.label
    frame = renderer.frame(plan, mesh)
    ref = render_reference(scene, mesh, mode)
    compare_float(f"parts-{mesh.name}-{mode}", frame.rgb, frame.alpha, ref.rgb, ref.alpha)


@pytest.mark.parametrize("mode", MODES)
def test_each_part_shows_its_own_colour(renderer, mode: str) -> None:
    """Ambient light only, Ka = 1: every pixel is its part's Od; the oracle says which part."""
    scene = Scene(output=OUT, lights=[], material={"ka": 1.0}, camera={"azimuth": 0.0, "elevation": 0.0})
    mesh = two_parts()
    frame = renderer.render(scene, mesh, shading=mode)
    ref = render_reference(scene, mesh, mode)
    both = (frame.alpha > 0.999) & (ref.alpha > 0)
    for colour in (RED, BLUE):
        part = both & np.all(np.abs(ref.rgb - colour) < 1e-9, axis=2)
        assert part.sum() > 0.3 * both.sum()  # each half shows, in its own colour
        off = np.abs(frame.rgb[part] - colour).max(axis=1)
        assert (off <= 1e-5).mean() >= 0.995  # a few pixels along the zig-zag seam may differ


def test_source_scene_renders_the_scene_material(renderer) -> None:
    scene = Scene(output=OUT, lights=LIGHTS, material={"source": "scene"})
    mesh = two_parts()
    plain = mesh_from_arrays(mesh.vertices, mesh.faces, name="plain")
    plan = build_plan(scene, mesh)
    assert not plan.variant.materials and "parts" not in plan.label and plan.lighting.surfaces is None
    image = pipeline.render_png(renderer, scene, mesh).to_numpy()
    np.testing.assert_array_equal(image, pipeline.render_png(renderer, scene, plain).to_numpy())


def test_per_part_override_by_name(renderer) -> None:
    green = (0.1, 0.8, 0.2)
    scene = Scene(output=OUT, lights=[], material={"ka": 1.0}, camera={"azimuth": 0.0, "elevation": 0.0},
                  parts={"blue": {"diffuse_color": green}})
    frame = renderer.render(scene, two_parts(), shading="flat")
    covered = frame.alpha > 0.999
    colours = {tuple(np.round(c, 5)) for c in frame.rgb[covered]}
    assert colours == {tuple(np.round(np.float32(RED), 5)), tuple(np.round(np.float32(green), 5))}
    # the red part keeps the file's colour; an override also applies with source "scene"
    from_scene = scene.model_copy(update={"material": scene.material.model_copy(update={"source": "scene"})})
    table = build_plan(from_scene, two_parts()).lighting.surfaces
    assert table is not None and np.allclose(table.diffuse[1] / table.diffuse[1].max(), np.array(green) / 0.8)


def test_one_material_needs_no_table(renderer) -> None:
    """Parts that all resolve to one material fold into the uniforms: no table, no 'parts' variant,
    the same picture as the mesh coloured by the scene."""
    sphere = _sphere()
    parts = (FileMaterial("a", diffuse_color=RED), FileMaterial("b", diffuse_color=RED))
    mesh = mesh_from_arrays(sphere.vertices, sphere.faces, name="one", parts=parts,
                            face_parts=np.arange(len(sphere.faces)) % 2)
    scene = Scene(output=OUT, lights=LIGHTS)
    plan = build_plan(scene, mesh)
    assert plan.lighting.surfaces is None and not plan.variant.materials
    plain = mesh_from_arrays(sphere.vertices, sphere.faces, name="plain")
    coloured = Scene(output=OUT, lights=LIGHTS, material={"diffuse_color": RED})
    image = pipeline.render_png(renderer, scene, mesh).to_numpy()
    np.testing.assert_array_equal(image, pipeline.render_png(renderer, coloured, plain).to_numpy())


def test_specular_only_where_a_part_has_it() -> None:
    matte = two_parts(shiny_blue=False)
    assert not build_plan(Scene(output=OUT, lights=LIGHTS), matte).variant.specular
    assert build_plan(Scene(output=OUT, lights=LIGHTS), two_parts()).variant.specular == "phong"
