"""Materials from real files, on the image: a two-part OBJ+MTL, a glTF with two primitives and
its .bin, a PLY with vertex colours and a 3MF with two coloured objects, written by the tests,
loaded by path and drawn in flat, Gouraud and Phong shading (EGL and OSMesa: `make test` runs this
suite on both).

Ambient light only (Ia = 1, no lights): every pixel is Ia·Ka·Od of its part (Ka the file's where
it gives one, else the scene's 1.0), computed here from the file's own numbers; tolerance 2/255 on
99.5 % of each part's pixels. Vertex colours vary over the face: their image is checked against the
float64 oracle and by its mean, which is the mean of the corner colours (affine interpolation,
viewed head on). ``material.source: scene`` draws every file in the scene's grey."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.gpu import GLRenderer
from app.mesh import Mesh, load_mesh
from app.oracle import render_reference
from app.scene import Output, Scene
from tests.imagecheck import LEVEL, compare_float
from tests.mesh.test_materials import PLY_HEAD, TWO_MTL, TWO_OBJ, srgb, two_object_3mf, two_primitive_gltf

MODES = ("flat", "gouraud", "phong")
FRONT = {"azimuth": 0.0, "elevation": 0.0}  # the triangles lie in z = 0, seen from +z
SCENE = {"output": Output(width=160, height=160, samples=1), "lights": [], "material": {"ka": 1.0},
         "camera": FRONT}


def write_files(folder: Path) -> dict[str, Path]:
    (folder / "two.obj").write_text(TWO_OBJ)
    (folder / "two.mtl").write_text(TWO_MTL)
    document, binary = two_primitive_gltf()
    document["buffers"][0]["uri"] = "pair.bin"
    (folder / "pair.gltf").write_text(json.dumps(document))
    (folder / "pair.bin").write_bytes(binary)
    (folder / "pair.3mf").write_bytes(two_object_3mf())
    ply = (PLY_HEAD.format(nv=3) + "property uchar red\nproperty uchar green\nproperty uchar blue\n"
           "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
           "0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n3 0 1 2\n")
    (folder / "corners.ply").write_text(ply)
    return {p.stem + p.suffix: p for p in folder.iterdir() if p.suffix in (".obj", ".gltf", ".3mf", ".ply")}


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Mesh]:
    folder = tmp_path_factory.mktemp("files")
    return {name: load_mesh(path) for name, path in write_files(folder).items()}


def expected_colours(mesh: Mesh) -> dict[str, np.ndarray]:
    """Ia·Ka·Od of each part from the file's own numbers (Ia = 1; the scene's Ka = 1 if none)."""
    assert mesh.materials is not None
    return {part.name: (1.0 if part.ka is None else part.ka) * np.array(part.diffuse_color or (1.0, 1.0, 1.0))
            for part in mesh.materials.parts}


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ["two.obj", "pair.gltf", "pair.3mf"])
def test_each_part_has_its_file_colour(
    renderer: GLRenderer, files: dict[str, Mesh], name: str, mode: str
) -> None:
    mesh = files[name]
    scene = Scene(**SCENE)
    frame = renderer.render(scene, mesh, shading=mode)
    ref = render_reference(scene, mesh, mode)
    both = (frame.alpha > 0.999) & (ref.alpha > 0.999)
    colours = expected_colours(mesh)
    assert len(colours) == 2 and len({tuple(c) for c in colours.values()}) == 2  # two distinct parts
    for part, colour in colours.items():
        region = both & np.all(np.abs(ref.rgb - colour) < 1e-9, axis=2)
        assert region.sum() > 200, f"{name}: part {part} hardly visible"
        off = np.abs(frame.rgb[region] - colour).max(axis=1)
        assert (off <= 2 * LEVEL).mean() >= 0.995, f"{name} {mode}: part {part} off by {off.max():.4f}"
    compare_float(f"{name}-{mode}", frame.rgb, frame.alpha, ref.rgb, ref.alpha)


def test_the_obj_parts_are_red_and_blue(files: dict[str, Mesh]) -> None:
    colours = expected_colours(files["two.obj"])  # MTL: red Ka 0.2 Kd 0.8 0 0; blue Kd 0 0 1, no Ka
    np.testing.assert_allclose(colours["red"], (0.2, 0.0, 0.0))
    np.testing.assert_allclose(colours["blue"], (0.0, 0.0, 1.0))
    gltf = expected_colours(files["pair.gltf"])  # baseColorFactor red (1, 0, 0) and blue (0, 0, 0.5)
    np.testing.assert_allclose(gltf["red"], (1.0, 0.0, 0.0))
    np.testing.assert_allclose(gltf["blue"], (0.0, 0.0, 0.5))
    orange = expected_colours(files["pair.3mf"])["orange"]  # displaycolor #FF8000 (sRGB)
    np.testing.assert_allclose(orange, (1.0, srgb(0x80), 0.0))


@pytest.mark.parametrize("mode", MODES)
def test_vertex_colours_are_interpolated_from_the_corners(
    renderer: GLRenderer, files: dict[str, Mesh], mode: str
) -> None:
    mesh = files["corners.ply"]
    scene = Scene(**SCENE)
    frame = renderer.render(scene, mesh, shading=mode)
    ref = render_reference(scene, mesh, mode)
    compare_float(f"ply-{mode}", frame.rgb, frame.alpha, ref.rgb, ref.alpha)
    covered = frame.alpha > 0.999
    assert covered.sum() > 2000
    mean = frame.rgb[covered].mean(axis=0)
    if mode == "flat":  # one colour per face: the mean of its corners
        np.testing.assert_allclose(frame.rgb[covered], 1 / 3, atol=1e-5)
    np.testing.assert_allclose(mean, (1 / 3, 1 / 3, 1 / 3), atol=0.03)  # red, green, blue corners


@pytest.mark.parametrize("name", ["two.obj", "pair.gltf", "pair.3mf", "corners.ply"])
def test_source_scene_draws_the_scene_material(
    renderer: GLRenderer, files: dict[str, Mesh], name: str
) -> None:
    scene = Scene(**{**SCENE, "material": {"ka": 1.0, "source": "scene"}})
    frame = renderer.render(scene, files[name], shading="gouraud")
    covered = frame.alpha > 0.999
    assert covered.sum() > 200
    np.testing.assert_allclose(frame.rgb[covered], 0.8, atol=2 * LEVEL)  # Ka·Od = 1 × 0.8 everywhere
