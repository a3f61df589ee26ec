"""glTF ``doubleSided`` (issue 20 item 3): a single-sided quad (the spec's default) seen from
behind is not drawn, as glTF viewers cull it; ``doubleSided: true`` draws its back lit with the
flipped normal, as Facet draws every other format; the oracle culls the same faces."""

from __future__ import annotations

import numpy as np
import pytest

from app.mesh import FileMaterial, load_mesh, mesh_from_arrays
from app.mesh.gltf_materials import mixed_sides_note
from app.oracle import render_reference
from app.plan.surfaces import resolve_surfaces
from app.scene import DirectionalLight, Output, Scene
from tests.mesh.test_textures_ply import PNG, ply_face_texcoords
from tests.textured_files import QUAD, quad_glb


def seen_from(azimuth: float) -> Scene:
    """The quad (facing +Z) from the front (0°) or from behind (180°), lit from the viewer's side."""
    toward = (0.0, 0.3, 1.0) if azimuth == 0.0 else (0.0, 0.3, -1.0)
    return Scene(output=Output(width=48, height=48, samples=1), lights=[DirectionalLight(direction=toward)],
                 camera={"azimuth": azimuth, "elevation": 0.0, "zoom": 1.3})


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_a_single_sided_quad_is_culled_from_behind(renderer, mode: str) -> None:
    mesh = load_mesh(quad_glb(PNG), "glb")
    assert mesh.materials is not None and mesh.materials.parts[0].double_sided is False
    front = renderer.render(seen_from(0.0), mesh, shading=mode)
    back = renderer.render(seen_from(180.0), mesh, shading=mode)
    assert front.alpha.mean() > 0.3 and back.alpha.max() == 0.0
    assert render_reference(seen_from(180.0), mesh, mode).alpha.max() == 0.0


@pytest.mark.parametrize("mode", ["flat", "gouraud", "phong"])
def test_a_double_sided_quad_is_lit_from_behind(renderer, mode: str) -> None:
    mesh = load_mesh(quad_glb(PNG, material={"doubleSided": True}), "glb")
    back = renderer.render(seen_from(180.0), mesh, shading=mode)
    reference = render_reference(seen_from(180.0), mesh, mode)
    assert back.alpha.mean() > 0.3
    covered = (back.alpha > 0.99) & (reference.alpha > 0.99)
    assert covered.mean() > 0.3
    assert np.quantile(np.abs(back.rgb[covered] - reference.rgb[covered]), 0.995) <= 2 / 255


def test_other_formats_stay_double_sided(renderer) -> None:
    ply = load_mesh(ply_face_texcoords(), "ply", siblings={"my tex.png": PNG})
    assert renderer.render(seen_from(180.0), ply, shading="flat").alpha.mean() > 0.3


def test_mixed_sides_are_drawn_double_sided_with_a_note() -> None:
    one, two = FileMaterial("one", double_sided=False), FileMaterial("two", double_sided=True)
    assert mixed_sides_note((one, two)) == [
        "1 of 2 parts are single-sided (glTF doubleSided false, e.g. 'one') and the others are not: every "
        "face is drawn double-sided"]
    assert mixed_sides_note((one, one)) == [] and mixed_sides_note((two,)) == []
    mesh = mesh_from_arrays(QUAD, np.array([[0, 1, 2], [0, 2, 3]]), parts=(one, two), face_parts=[0, 1])
    assert resolve_surfaces(Scene(), mesh).cull_back is False
    single = mesh_from_arrays(QUAD, np.array([[0, 1, 2], [0, 2, 3]]), parts=(one, one), face_parts=[0, 1])
    assert resolve_surfaces(Scene(), single).cull_back is True
    assert resolve_surfaces(Scene(material={"source": "scene"}), single).cull_back is False
