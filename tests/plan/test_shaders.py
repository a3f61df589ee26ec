"""Variant assembly is pure string work: tested without GL, plus one check that the compiled
program really lacks the terms a scene does not need."""

from __future__ import annotations

import re

import numpy as np

from app.plan import make_view, resolve_lighting
from app.plan.variants import GLSL_VERSION, Shading, VariantKey, assemble, variant_for
from app.scene import DepthCue, DirectionalLight, Material, PointLight, Scene


def key_for(scene: Scene, shading: Shading, mesh_closed: bool = False) -> VariantKey:
    """The variant of ``scene`` for a mesh in the unit sphere (the lighting resolved as a plan does)."""
    view = make_view(scene.camera, scene.output.width, scene.output.height)
    return variant_for(resolve_lighting(scene, view, np.zeros(3), 1.0), shading, mesh_closed)


def _defines(source: str) -> set[str]:
    return set(re.findall(r"^#define (\w+)", source, flags=re.M))


def test_ks_zero_has_no_specular_variant() -> None:
    key = key_for(Scene(material=Material(ks=0.0)), "phong")
    assert key.specular is None
    vertex, fragment = assemble(key)
    assert not {d for d in _defines(fragment) if d.startswith("SPECULAR")}
    assert "VIEWER_LOCAL" not in _defines(fragment)  # V is only needed by the specular term


def test_directional_only_has_no_attenuation() -> None:
    key = key_for(Scene(lights=[DirectionalLight()]), "gouraud")
    assert key.directional and not key.point
    assert "HAS_POINT" not in _defines(assemble(key)[0])


def test_point_light_and_depth_cue_and_viewer() -> None:
    scene = Scene(lights=[PointLight()], depth_cue=DepthCue(), viewer="infinite", specular_model="blinn")
    key = key_for(scene, "phong")
    defines = _defines(assemble(key)[1])
    assert {"HAS_POINT", "DEPTH_CUE", "SPECULAR_BLINN", "SHADING_PHONG"} <= defines
    assert "VIEWER_LOCAL" not in defines and "HAS_DIRECTIONAL" not in defines


def test_zero_lights_is_ambient_only() -> None:
    key = key_for(Scene(lights=[]), "flat")
    assert key == VariantKey(shading="flat", two_sided=True)
    assert key.label() == "flat+nospec+2side"


def test_up_to_eight_lights_of_a_kind_are_compiled_in_more_are_data() -> None:
    keys = {n: key_for(Scene(lights=[DirectionalLight()] * n), "phong") for n in (1, 2, 8, 9, 64, 1024)}
    assert keys[1] != keys[2] != keys[8]
    assert {"LIGHTS_UNIFORM", "NUM_DIR_LIGHTS 2", "NUM_POINT_LIGHTS 0"} <= set(keys[2].defines())
    assert keys[2].label().split("+")[2] == "dir2"
    assert keys[9] == keys[64] == keys[1024] and hash(keys[9]) == hash(keys[1024])  # one storage variant
    assert "LIGHTS_STORAGE" in keys[9].defines() and "NUM_DIR_LIGHTS" not in " ".join(keys[9].defines())
    assert "dir*" in keys[9].label()
    mixed = key_for(Scene(lights=[DirectionalLight()] * 2 + [PointLight()] * 9), "phong")
    assert (mixed.directional, mixed.point) == (-1, -1)  # more than 8 of one kind: both counted at run time


def test_closed_mesh_needs_no_back_faces() -> None:
    assert not key_for(Scene(), "gouraud", mesh_closed=True).two_sided
    assert key_for(Scene(), "gouraud", mesh_closed=False).two_sided
    assert not key_for(Scene(), "phong", mesh_closed=False).two_sided  # Phong flips N per pixel


def test_sources_start_with_version_and_share_one_lighting_chunk() -> None:
    vertex, fragment = assemble(VariantKey(shading="phong", specular="phong", directional=1))
    assert vertex.startswith(GLSL_VERSION + "\n") and fragment.startswith(GLSL_VERSION + "\n")
    assert vertex.count("vec3 illuminate(") == 1 and fragment.count("vec3 illuminate(") == 1


def test_compiled_program_has_no_specular_uniforms(renderer) -> None:
    """GL check: the Ks = 0 program exposes no specular inputs; the Ks > 0 one does."""
    dull = renderer.programs.get(key_for(Scene(material=Material(ks=0.0)), "phong"))
    shiny = renderer.programs.get(key_for(Scene(material=Material(ks=0.5)), "phong"))
    assert "u_specular_color" not in dull and "u_m" not in dull
    assert "u_specular_color" in shiny and "u_m" in shiny


def test_program_cache_compiles_once(renderer) -> None:
    key = VariantKey(shading="gouraud", specular="blinn", point=1, depth_cue=True)
    before = renderer.programs.misses
    first = renderer.programs.get(key)
    second = renderer.programs.get(key)
    assert first is second
    assert renderer.programs.misses - before <= 1


def test_the_two_read_backs_share_one_resolve() -> None:
    """Both compute programs resolve MSAA with the same resolve.glsl, so their values agree bit
    for bit; single-sample images read the texel itself."""
    from app.plan.variants import assemble_clamp8, assemble_resolve

    ms8, single8, resolve = assemble_clamp8(True), assemble_clamp8(False), assemble_resolve()
    assert "#define MULTISAMPLE" in ms8 and "#define MULTISAMPLE" in resolve
    assert "#define MULTISAMPLE" not in single8
    chunk = ms8[: ms8.index("// Compute stage")]
    assert resolve.startswith(chunk) and "vec4 resolved(ivec2 p)" in chunk
    assert "resolved(p)" in ms8 and "resolved(p)" in resolve
