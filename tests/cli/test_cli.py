"""`facet render` on every format and built-in; bad input exits non-zero with one line and
leaves no file behind."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from app.cli.main import main
from app.image.encode import decode_image
from app.image.png import decode_png
from app.mesh import builtin_names
from app.scene import parse_light

FORMATS = ["stl", "obj", "ply", "off", "glb"]


@pytest.fixture(scope="module")
def mesh_files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("meshes")
    shape = trimesh.creation.icosphere(subdivisions=2)
    files = {}
    for fmt in FORMATS:
        path = folder / f"sphere.{fmt}"
        shape.export(path)
        files[fmt] = path
    return files


@pytest.mark.parametrize("fmt", FORMATS)
def test_render_each_format(mesh_files, tmp_path: Path, fmt: str) -> None:
    out = tmp_path / f"{fmt}.png"
    assert main(["render", str(mesh_files[fmt]), "-o", str(out), "--size", "48x32", "--samples", "1"]) == 0
    image = decode_png(out.read_bytes())
    np.testing.assert_equal(image.shape, (32, 48, 3))
    assert image.max() > 50  # lit, not blank


@pytest.mark.parametrize("name", builtin_names())
def test_render_each_builtin(tmp_path: Path, name: str) -> None:
    out = tmp_path / f"{name}.png"
    assert main(["render", name, "-o", str(out), "--size", "40"]) == 0
    np.testing.assert_equal(decode_png(out.read_bytes()).shape, (40, 40, 3))


def test_flags_override_the_scene_file(tmp_path: Path) -> None:
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"material": {"ks": 0.0}, "output": {"width": 20, "height": 20}}))
    out = tmp_path / "o.png"
    argv = ["render", "cube", "-o", str(out), "--scene", str(scene), "--size", "30x10", "--bits", "16"]
    light = "point:2,2,2:1,0.5,0:1,0,0"
    assert main([*argv, "--transparent", "--light", light]) == 0
    assert out.read_bytes()[24:26] == b"\x10\x06"  # IHDR: bit depth 16, colour type 6 (RGBA)


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args], capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize(
    ("content", "suffix"),
    [
        (b"", ".stl"),
        (b"\x00" * 80 + (1000).to_bytes(4, "little") + b"\x01" * 30, ".stl"),
        (b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0", ".stl"),
        (b"garbage \xff\xfe not a mesh", ".obj"),
        (b"ply\nformat binary_little_endian 1.0\nelement vertex 100\n", ".ply"),
        (b"glTF\x02\x00\x00\x00\xff\xff\xff\xff", ".glb"),
        (b"v 0 0 0\nv 1 0 0\nf 1 2 9\n", ".obj"),
    ],
)
def test_bad_files_exit_nonzero_with_one_line_and_no_output(
    tmp_path: Path, content: bytes, suffix: str
) -> None:
    src = tmp_path / f"bad{suffix}"
    src.write_bytes(content)
    out = tmp_path / "out.png"
    result = _run("render", str(src), "-o", str(out))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("facet: error: ")
    assert "Traceback" not in result.stderr
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == [src.name]  # no temp file left either


def test_bad_scene_value_names_the_field(tmp_path: Path) -> None:
    result = _run("render", "cube", "-o", str(tmp_path / "x.png"), "--m", "-3")
    assert result.returncode == 2
    assert "material.m" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "x.png").exists()


def test_unknown_mesh_name(tmp_path: Path) -> None:
    result = _run("render", "no-such-mesh", "-o", str(tmp_path / "x.png"))
    assert result.returncode == 2 and "built-in" in result.stderr


def test_parse_light() -> None:
    expected = {"type": "directional", "direction": [0.0, 1.0, 0.0]}
    assert parse_light("dir:0,1,0") == expected
    light = parse_light("point:1,2,3:0.5,0.5,0.5:1,0.1,0.01")
    np.testing.assert_equal(light["attenuation"], [1.0, 0.1, 0.01])
    np.testing.assert_equal(light["color"], [0.5, 0.5, 0.5])


def test_info_schema_meshes() -> None:
    info = _run("info", "--json")
    assert info.returncode == 0
    assert json.loads(info.stdout)["backend"] in ("egl", "osmesa")
    schema = _run("schema")
    assert json.loads(schema.stdout)["title"] == "Scene"
    listing = _run("meshes")
    assert "teapot" in listing.stdout and "icosphere3" in listing.stdout


def test_render_writes_atomically(tmp_path: Path) -> None:
    out = tmp_path / "same.png"
    out.write_bytes(b"old")
    assert main(["render", "apex", "-o", str(out), "--size", "16"]) == 0
    assert np.asarray(decode_png(out.read_bytes())).shape == (16, 16, 3)


@pytest.mark.parametrize(
    ("name", "pillow_format"),
    [("x.webp", "WEBP"), ("x.avif", "AVIF"), ("x.JPG", "JPEG"), ("x.png", "PNG"), ("x.img", "PNG")],
)
def test_render_takes_the_format_from_the_output_extension(tmp_path: Path, name: str, pillow_format: str):
    out = tmp_path / name
    assert main(["render", "cube", "-o", str(out), "--size", "40x24", "--samples", "1"]) == 0
    with Image.open(out) as image:
        assert (image.format, image.size) == (pillow_format, (40, 24))


def test_render_lossless_webp_equals_the_png_and_format_conflicts_exit_2(tmp_path: Path) -> None:
    flags = ["--size", "40x24", "--samples", "1"]
    assert main(["render", "teapot", "-o", str(tmp_path / "a.png"), *flags]) == 0
    assert main(["render", "teapot", "-o", str(tmp_path / "a.webp"), "--lossless", *flags]) == 0
    webp, png = (tmp_path / "a.webp").read_bytes(), (tmp_path / "a.png").read_bytes()
    assert np.array_equal(decode_image(webp), decode_png(png))
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps({"output": {"format": "avif"}}))
    done = _run("render", "cube", "-o", str(tmp_path / "b.webp"), "--scene", str(scene))
    assert done.returncode == 2 and "output.format avif" in done.stderr and not (tmp_path / "b.webp").exists()
    done = _run("render", "cube", "-o", str(tmp_path / "c.webp"), "--bits", "16")
    assert done.returncode == 2 and "16-bit output needs format png" in done.stderr
