"""STEP, IGES and BREP through OpenCascade (app/mesh/cad.py, the ``facet[cad]`` extra).

The files are tests/mesh/data/bench.* (written by tests/mesh/data/make_cad.py): a red block with a
blue top face (a face's colour), a peg whose instance is green and a plate inheriting the yellow of
its tray's instance. Under ambient light alone (no lights, Ka = Ia = 1) every pixel of a part is
its Od, so each part's colour must appear in the picture within 2/255 (one rounding of the 8-bit
target plus one of the sRGB-to-linear decode in the file's colour)."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from unittest.mock import patch

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from PIL import Image

from app.common.errors import MeshError
from app.mesh import cad, load_mesh
from app.mesh.cad_check import check_cad
from app.scene import Material
from app.settings import CAD_EXTRA, cad_available, unavailable_formats
from tests.hostile.make_corpus import step_assembly
from tests.server import ROOT, Server

pytestmark = pytest.mark.skipif(not cad_available(), reason=f"needs the CAD extra ({CAD_EXTRA})")

DATA = Path(__file__).resolve().parent / "data"
TOLERANCE = 2 / 255


def srgb(byte: int) -> float:
    c = byte / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def linear(rgb: tuple[int, int, int]) -> tuple[float, float, float]:
    return (srgb(rgb[0]), srgb(rgb[1]), srgb(rgb[2]))


RED, BLUE, GREEN, YELLOW = (200, 30, 30), (40, 60, 220), (30, 180, 60), (230, 200, 40)  # as make_cad.py
SCENE_OD = Material().diffuse_color  # a part without a colour of its own (Ka = 1)
AMBIENT = {"lights": [], "material": {"ka": 1.0}, "preset": None, "output": {"width": 160, "height": 160}}


def expected_colours(name: str) -> list[tuple[float, float, float]]:
    """The parts' Od: OpenCascade's IGES writer put the peg instance's green on its caps only, so
    the peg's side has none of its own (the scene's Od) in bench.igs."""
    colours = [linear(rgb) for rgb in (RED, BLUE, GREEN, YELLOW)]
    return colours if name.endswith(".step") else [*colours, SCENE_OD]


def colours_in(png: bytes | Path, expected: list[tuple[float, float, float]]) -> dict[str, int]:
    """How many pixels lie within TOLERANCE of each expected colour (linear 8-bit output), and of none
    (the black background excluded)."""
    image = Image.open(png if isinstance(png, Path) else io.BytesIO(png)).convert("RGB")
    pixels = np.asarray(image, dtype=np.float64).reshape(-1, 3) / 255.0
    pixels = pixels[pixels.max(axis=1) > TOLERANCE]
    counts = {}
    matched = np.zeros(len(pixels), bool)
    for colour in expected:
        near = (np.abs(pixels - np.asarray(colour)) <= TOLERANCE + 1e-9).all(axis=1)
        counts[str(tuple(round(c, 3) for c in colour))] = int(near.sum())
        matched |= near
    counts["other"] = int((~matched).sum())
    return counts


def assert_each_colour_drawn(counts: dict[str, int]) -> None:
    """Every part's colour covers >= 100 pixels; others (MSAA edges between parts) < 15 % of the drawn."""
    drawn = sum(counts.values())
    parts = {k: v for k, v in counts.items() if k != "other"}
    assert {k: v >= 100 for k, v in parts.items()} == dict.fromkeys(parts, True), counts
    assert counts["other"] < 0.15 * drawn


def test_step_assembly_parts_with_inherited_colours():
    mesh = load_mesh(DATA / "bench.step")
    parts = {part.name: part.diffuse_color for part in mesh.materials.parts}
    assert sorted(parts) == ["block", "block (2)", "peg", "plate"]
    for name, rgb in (("block", RED), ("block (2)", BLUE), ("peg", GREEN), ("plate", YELLOW)):
        assert_allclose(parts[name], linear(rgb), atol=1e-5)  # OpenCascade decodes the file's sRGB
    counts = np.bincount(mesh.materials.face_parts, minlength=4)
    assert counts[mesh.materials.names.index("block (2)")] == 2  # the top face: two triangles
    assert mesh.normals is not None and mesh.closed is False  # B-rep faces meet at seams, unshared


def test_normals_are_opencascades_with_hard_edges():
    mesh = load_mesh(DATA / "bench.step")
    block = mesh.materials.names.index("block")
    corners = np.unique(mesh.faces[mesh.materials.face_parts == block])
    normals = mesh.normals[corners]
    # each box face has its own vertices: normals are exactly the axes (no averaging over the edge)
    assert_allclose(np.sort(np.abs(normals), axis=1), np.tile([0.0, 0.0, 1.0], (len(corners), 1)), atol=1e-9)
    peg = mesh.materials.names.index("peg")
    side = np.unique(mesh.faces[mesh.materials.face_parts == peg])
    radial = mesh.normals[side][np.abs(mesh.normals[side][:, 2]) < 0.5]
    assert len(radial) >= 8 and np.abs(radial[:, 2]).max() < 1e-9  # the cylinder's side: radial normals


def test_iges_and_brep():
    iges = load_mesh(DATA / "bench.igs")
    colours = {part.diffuse_color for part in iges.materials.parts} - {None}
    for rgb in (RED, BLUE, GREEN, YELLOW):
        assert min(np.abs(np.subtract(c, linear(rgb))).max() for c in colours) < 1e-5
    brep = load_mesh(DATA / "bench.brep")
    assert [(p.name, p.diffuse_color) for p in brep.materials.parts] == [("SOLID", None)]
    assert brep.triangle_count == load_mesh(DATA / "bench.step").triangle_count


@pytest.mark.parametrize("name,kind", [("bench.step", "step"), ("bench.igs", "iges"), ("bench.brep", "brep")])
def test_bytes_are_sniffed(name, kind):
    data = (DATA / name).read_bytes()
    assert cad.sniff(data) == kind
    assert load_mesh(data).triangle_count == load_mesh(DATA / name).triangle_count


def _cli(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True, text=True,
                          timeout=180, cwd=ROOT, env=env)


@pytest.mark.parametrize("name", ["bench.step", "bench.igs"])
def test_facet_render_draws_each_colour_under_ambient_light(tmp_path, name):
    scene = tmp_path / "ambient.json"
    scene.write_text(json.dumps(AMBIENT))
    run = _cli("render", str(DATA / name), "--scene", str(scene), "-o", str(tmp_path / "out.png"))
    assert run.returncode == 0, run.stderr
    assert run.stdout == ""  # OpenCascade's progress messages are silenced
    expected = expected_colours(name)
    assert_each_colour_drawn(colours_in(tmp_path / "out.png", expected))


def test_facet_thumbs_renders_step_iges_and_brep(tmp_path):
    src = tmp_path / "cad"
    src.mkdir()
    for name in ("bench.step", "bench.igs", "bench.brep"):
        (src / name).write_bytes((DATA / name).read_bytes())
    scene = tmp_path / "ambient.json"
    scene.write_text(json.dumps(AMBIENT))
    run = _cli("thumbs", str(src), "-o", str(tmp_path / "out"), "--scene", str(scene), "--no-progress")
    assert run.returncode == 0, run.stderr
    pngs = sorted(p.name for p in (tmp_path / "out").rglob("*.png"))
    assert len(pngs) == 3, pngs
    step_png = next((tmp_path / "out").rglob("bench.step*.png"), None) or next(
        p for p in (tmp_path / "out").rglob("*.png") if "step" in p.name)
    assert_each_colour_drawn(colours_in(step_png, [linear(c) for c in (RED, BLUE, GREEN, YELLOW)]))


def test_a_part_scaled_by_1000_gives_the_same_picture(tmp_path):
    scene = tmp_path / "lit.json"
    lit = {**AMBIENT, "lights": [{"type": "directional", "direction": [1, -2, 3]}], "material": {"ka": 0.2}}
    scene.write_text(json.dumps(lit))
    images = []
    for name in ("bench.step", "bench_x1000.step"):
        run = _cli("render", str(DATA / name), "--scene", str(scene), "-o", str(tmp_path / name))
        assert run.returncode == 0, run.stderr
        images.append(np.asarray(Image.open(tmp_path / name).convert("RGB"), dtype=np.int16))
    small, large = load_mesh(DATA / "bench.step"), load_mesh(DATA / "bench_x1000.step")
    assert small.triangle_count == large.triangle_count
    diff = np.abs(images[0] - images[1])
    assert diff.max() <= 2  # the same triangles in normalised space, up to float rounding


def test_http_render_with_colours_and_formats_listed():
    scene = json.dumps(AMBIENT)
    with Server({"FACET_WORKERS": "1"}) as server, server.client() as client:
        listing = client.get("/v1/meshes").json()
        assert {"step", "stp", "iges", "igs", "brep"} <= set(listing["formats"])
        assert listing["unavailable"] == {}
        for name in ("bench.step", "bench.igs"):
            upload = {"mesh": (name, (DATA / name).read_bytes())}
            r = client.post("/v1/render", files=upload, data={"scene": scene}, timeout=120)
            assert (r.status_code, r.headers["content-type"]) == (200, "image/png"), r.text
            assert_each_colour_drawn(colours_in(r.content, expected_colours(name)))
        r = client.post("/v1/render", files={"mesh": ("cut.step", (DATA / "bench.step").read_bytes()[:5000])})
        assert (r.status_code, r.json()["field"]) == (422, "mesh") and "truncated" in r.json()["message"]
        assert client.get("/readyz").status_code == 200


def test_a_tessellation_past_the_time_bound_is_killed_at_it():
    # FACET_CAD_SECONDS=0.5: OpenCascade's import alone takes longer, so the child is past the bound
    code = ("import time; from app.mesh import load_mesh\n"
            "t = time.monotonic()\n"
            "try: load_mesh('tests/mesh/data/bench.step')\n"
            "except Exception as e: print(e.status, round(time.monotonic() - t, 3), e.message)\n")
    env = {**os.environ, "FACET_CAD_SECONDS": "0.5"}
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env,
                         timeout=60)
    status, seconds, message = run.stdout.split(" ", 2)
    assert (status, "FACET_CAD_SECONDS" in message) == ("413", True), run.stdout + run.stderr
    assert float(seconds) < 0.5 + 2.0  # the bound, plus fork, kill and reap (margin 2 s on 2 busy cores)


def test_without_the_extra_cad_files_are_a_415_naming_it(monkeypatch):
    monkeypatch.setattr(cad, "cad_available", lambda: False)
    with pytest.raises(MeshError) as refused:
        load_mesh(DATA / "bench.step")
    assert (refused.value.status, CAD_EXTRA in refused.value.message) == (415, True)
    monkeypatch.setattr("app.settings.cad_available", lambda: False)
    assert unavailable_formats() == dict.fromkeys(("step", "stp", "iges", "igs", "brep"), CAD_EXTRA)


def test_a_cold_stl_render_imports_no_cad_module(tmp_path):
    stl = tmp_path / "tri.stl"
    stl.write_bytes(b"\0" * 80 + (1).to_bytes(4, "little") + np.array(
        [0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1, 0], "<f4").tobytes() + b"\0\0")
    code = ("import json, sys; from app.cli.main import main\n"
            "status = main(['render', sys.argv[1], '-o', sys.argv[2]])\n"
            "cad = sorted(m for m in sys.modules if m.startswith(('app.mesh.cad', 'OCP')))\n"
            "print(json.dumps([status, cad]))\n")
    found = {}
    for mesh in (stl, DATA / "bench.brep"):
        command = [sys.executable, "-c", code, str(mesh), str(tmp_path / "out.png")]
        run = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=180)
        found[mesh.suffix] = json.loads(run.stdout.splitlines()[-1])
    assert found[".stl"] == [0, []]
    # the control: a CAD file loads the reader in this process, and OpenCascade only in its child
    assert found[".brep"] == [0, ["app.mesh.cad", "app.mesh.cad_check"]]


def test_refused_before_opencascade_runs():
    step = (DATA / "bench.step").read_bytes()
    cases = {
        "truncated": (step[: len(step) // 2], 422),
        "binary data": (step[:200] + bytes(range(256)) * 8 + step[-200:], 422),
        "contains itself": (step.replace(b"ENDSEC;\nEND-ISO", b"#99990=NEXT_ASSEMBLY_USAGE_OCCURRENCE("
                                         b"'a','b','',#99991,#99991,$);\nENDSEC;\nEND-ISO"), 422),
    }
    for reason, (data, status) in cases.items():
        start = time.process_time()
        with pytest.raises(MeshError) as refused:
            load_mesh(data, "step")
        message = refused.value.message
        assert (refused.value.status, reason in message) == (status, True), message
        assert time.process_time() - start < 0.2  # the parent's own check: no child, no OpenCascade


def _expanded(children: dict[int, list[int]], node: int) -> int:
    """Instances under ``node`` by brute-force expansion (the oracle of the memoised count)."""
    return 1 + sum(_expanded(children, kid) for kid in children.get(node, []))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 8), st.integers(1, 8)), max_size=30))
def test_the_assembly_count_is_exact_and_finds_every_cycle(links):
    """With the limit at 50: an acyclic tree is refused (413) exactly when some product places more
    than 50 instances (brute-force expansion); a cyclic one is always refused."""
    children: dict[int, list[int]] = {}
    for parent, child in links:
        children.setdefault(parent, []).append(child)
    reach = {n: set(children.get(n, [])) for n in range(1, 9)}
    for _ in range(8):
        reach = {n: r | {m for k in r for m in reach[k]} for n, r in reach.items()}
    cyclic = any(n in reach[n] for n in reach)
    with patch("app.mesh.cad_check.MAX_INSTANCES", 50):
        try:
            check_cad(step_assembly(links), "step")
            status = None
        except MeshError as refused:
            status = refused.status
    if cyclic:
        assert status in (413, 422)
    else:
        over = max((_expanded(children, n) for n in children), default=0) > 50
        assert status == (413 if over else None)


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_damaged_step_is_passed_on_or_refused_with_a_4xx(data):
    step = bytearray((DATA / "bench.step").read_bytes())
    cut = data.draw(st.integers(0, len(step)))
    for _ in range(data.draw(st.integers(0, 8))):
        step[data.draw(st.integers(0, len(step) - 1))] = data.draw(st.integers(0, 255))
    start = time.process_time()
    try:
        check_cad(bytes(step[:cut]) if data.draw(st.booleans()) else bytes(step), "step")
    except MeshError as refused:
        assert 400 <= refused.status < 500
    assert time.process_time() - start < 0.2  # linear checks on a 42 KB file


def test_the_other_extensions_name_the_same_readers(tmp_path):
    for source, alias in (("bench.step", "BENCH.STP"), ("bench.igs", "bench.IGES")):
        (tmp_path / alias).write_bytes((DATA / source).read_bytes())
        assert load_mesh(tmp_path / alias).triangle_count == load_mesh(DATA / source).triangle_count
