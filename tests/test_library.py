"""The Python API (app/library.py, docs/python.md): every kind of mesh input, the result's
conversions, thread affinity, and every Python snippet of the README and docs/python.md run."""

from __future__ import annotations

import contextlib
import io
import re
import threading
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

import app
from app import Renderer, RenderResult, Scene, UsageError, render
from app.gpu import WrongThread
from app.image import decode_png
from app.mesh import load_builtin
from tests.server import Server

ROOT = Path(__file__).resolve().parents[1]
SNIPPET = re.compile(r"```python\n(.*?)```", re.S)


def _same_image(a: RenderResult, b: RenderResult) -> None:
    np.testing.assert_array_equal(a.to_numpy(), b.to_numpy())


def test_every_kind_of_mesh_input_renders(tmp_path: Path) -> None:
    box = trimesh.creation.box()
    path = tmp_path / "box.stl"
    box.export(path)
    from_path = render(path, size=64)
    from_str = render(str(path), size=64)
    from_bytes = render(path.read_bytes(), size=64)
    from_trimesh = render(box, size=64)
    from_arrays = render((box.vertices, box.faces), size=64)
    builtin = render("cube", size=64)
    for result in (from_path, from_str, from_bytes, from_trimesh, from_arrays, builtin):
        assert result.to_numpy().shape == (64, 64, 3)
        assert result.to_numpy().max() > 0  # something lit
    _same_image(from_path, from_str)
    _same_image(from_path, from_bytes)  # the same file's bytes: the same mesh
    _same_image(from_trimesh, from_arrays)  # trimesh's arrays, not merged: the same mesh
    covered = from_path.to_numpy().sum(axis=2) > 0
    assert abs(int(covered.sum()) - int((from_trimesh.to_numpy().sum(axis=2) > 0).sum())) <= 16


def test_arrays_with_normals_and_a_trimesh_scene() -> None:
    sphere = trimesh.creation.icosphere(subdivisions=2)
    normals = sphere.vertices / np.linalg.norm(sphere.vertices, axis=1, keepdims=True)  # exact for a sphere
    with_normals = render((sphere.vertices, sphere.faces, normals), size=48)
    assert with_normals.to_numpy().max() > 0
    scene = trimesh.Scene()
    scene.add_geometry(sphere, transform=trimesh.transformations.translation_matrix([5.0, 0.0, 0.0]))
    placed = render(scene, size=48)  # recentred: the picture of the sphere at the origin
    at_origin = render((sphere.vertices, sphere.faces), size=48)
    difference = np.abs(placed.to_numpy().astype(int) - at_origin.to_numpy().astype(int))
    assert difference.max() <= 2 and (difference > 0).mean() < 0.01  # float rounding of the move only


def test_result_conversions() -> None:
    result = render("teapot", size=(96, 64))
    pixels = result.to_numpy()
    assert pixels.shape == (64, 96, 3) and pixels.dtype == np.uint8
    assert result.to_numpy() is not result.pixels  # a copy
    np.testing.assert_array_equal(decode_png(result.png), pixels)
    png = result._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png == result.png
    image = result.to_pil()
    assert image.size == (96, 64)
    np.testing.assert_array_equal(np.asarray(image.convert("RGB")), pixels)
    deep = render("teapot", size=32, bits=16, transparent=True)
    assert deep.to_numpy().shape == (32, 32, 4) and deep.to_numpy().dtype == np.uint16
    assert deep.to_pil().size == (32, 32)


def test_save_writes_the_png(tmp_path: Path) -> None:
    result = render("cube", size=32)
    target = result.save(tmp_path / "out" / "cube.png")
    assert target.read_bytes() == result.png
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["cube.png"]  # no temp file left


def test_overrides_are_the_cli_names_and_validated() -> None:
    result = render("teapot", Scene(material={"ks": 0.0}), shading="flat", size=48, azimuth=90,
                    light=["dir:0,1,1"])
    assert result.shading == "flat" and "nospec" in result.variant
    same = render("teapot", {"material": {"ks": 0.0}, "shading": "flat", "camera": {"azimuth": 90},
                             "lights": [{"type": "directional", "direction": [0, 1, 1]}],
                             "output": {"width": 48, "height": 48}})
    _same_image(result, same)
    with pytest.raises(UsageError, match="material.ks"):
        render("teapot", ks=1.5)
    with pytest.raises(UsageError, match="unknown scene override 'kss'"):
        render("teapot", kss=0.5)
    with pytest.raises(UsageError, match="cannot render a float"):
        render(3.5)  # type: ignore[arg-type]


def test_bad_meshes_raise_mesh_error(tmp_path: Path) -> None:
    with pytest.raises(app.MeshError, match="empty"):
        render(b"")
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"not an stl at all")
    with pytest.raises(app.MeshError) as error:
        render(bad)
    assert error.value.status == 422 and error.value.field == "mesh"


def test_a_renderer_belongs_to_its_thread() -> None:
    with Renderer() as renderer:
        mine = renderer.render("cube", size=32)
        caught: list[BaseException] = []

        def elsewhere() -> None:
            try:
                renderer.render("cube", size=32)
            except BaseException as exc:  # noqa: BLE001 - what the other thread saw
                caught.append(exc)

        thread = threading.Thread(target=elsewhere)
        thread.start()
        thread.join()
        assert len(caught) == 1 and isinstance(caught[0], WrongThread)
        assert "created on another thread" in str(caught[0])
        assert renderer.render("cube", size=32).png == mine.png  # still fine on its own thread
    with pytest.raises(UsageError, match="closed"):
        renderer.render("cube")


def test_render_keeps_one_renderer_per_thread() -> None:
    results: dict[str, bytes] = {}

    def work(name: str) -> None:
        results[name] = render("icosphere2", size=32).png

    threads = [threading.Thread(target=work, args=(f"t{i}",)) for i in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(results) == 2 and len(set(results.values())) == 1
    assert results["t0"] == render("icosphere2", size=32).png


def test_importing_app_does_not_load_gl() -> None:
    import subprocess
    import sys

    code = "import sys, app, app.scene, app.settings; print('moderngl' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert out.stdout.strip() == "False"


def _snippets(path: Path) -> list[str]:
    return SNIPPET.findall(path.read_text())


DOCUMENTED_SERVER = "http://127.0.0.1:8000"  # where the README's HTTP snippets expect `make serve`


@pytest.mark.parametrize("doc", ["README.md", "docs/python.md"])
def test_documented_snippets_run(doc: str, tmp_path: Path, monkeypatch, capsys) -> None:
    snippets = _snippets(ROOT / doc)
    assert snippets  # the page shows the API
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__snippet__"}
    with contextlib.ExitStack() as stack:
        server = None
        for code in snippets:
            if DOCUMENTED_SERVER in code:  # the HTTP examples talk to a real server on a free port
                server = server or stack.enter_context(Server({"FACET_WORKERS": "1"}))
                code = code.replace(DOCUMENTED_SERVER, server.url)
            exec(compile(code, f"{doc} snippet", "exec"), namespace)  # noqa: S102 - the docs' own code
    written = sorted(p.name for p in tmp_path.glob("*.png"))
    assert written  # the snippets save images
    for name in written:
        with Image.open(io.BytesIO((tmp_path / name).read_bytes())) as image:
            assert image.size[0] > 0
    assert "Traceback" not in capsys.readouterr().out


def test_builtin_meshes_are_the_same_object() -> None:
    assert app.load_mesh is not None and load_builtin("cube") is load_builtin("cube")
