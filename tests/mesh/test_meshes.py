"""Tests for app.meshes (and the normals it re-exports from app.normals)."""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from app.mesh import (
    Mesh,
    MeshError,
    builtin_info,
    builtin_names,
    content_digest,
    face_normals,
    load_builtin,
    load_mesh,
    mesh_from_arrays,
    sandbox,
    vertex_normals,
)
from app.settings import FORMATS

MESH_DIR = Path(__file__).resolve().parents[2] / "meshes"
EXPECTED_BUILTINS = ["teapot", *(f"icosphere{k}" for k in range(7)), "cube", "apex", "sheet", "bump"]


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def signed_volume(m: Mesh) -> float:
    v, f = m.vertices, m.faces
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)


def assert_same_triangles(va, fa, vb, fb, tol: float) -> None:
    """Same set of triangles (with the same winding), whatever the vertex/face order."""
    ta, tb = np.asarray(va)[fa], np.asarray(vb)[fb]
    assert ta.shape == tb.shape
    ca, cb = ta.mean(axis=1), tb.mean(axis=1)
    match = np.argmin(((ca[:, None, :] - cb[None, :, :]) ** 2).sum(-1), axis=1)
    assert len(np.unique(match)) == len(match)
    tb = tb[match]
    err = np.min([np.abs(ta - np.roll(tb, r, axis=1)).max(axis=(1, 2)) for r in range(3)], axis=0)
    assert err.max() <= tol


def assert_unit_finite(n: np.ndarray) -> None:
    assert np.isfinite(n).all()
    assert np.abs(np.linalg.norm(n, axis=1) - 1.0).max() <= 1e-9


@pytest.fixture(scope="module")
def reference() -> trimesh.Trimesh:
    ico = trimesh.creation.icosphere(subdivisions=2)
    return trimesh.Trimesh(ico.vertices * 3.0 + [1.0, -2.0, 0.5], ico.faces, process=False)


# ----------------------------------------------------------------------------------- built-ins


def test_builtin_names_and_info():
    assert builtin_names() == EXPECTED_BUILTINS
    info = builtin_info()
    assert [i["name"] for i in info] == EXPECTED_BUILTINS
    for i in info:
        assert set(i) == {"name", "description", "triangles", "vertices"}
        assert isinstance(i["description"], str) and 0 < len(i["description"]) < 120
        assert "\n" not in i["description"]


@pytest.mark.parametrize("name", EXPECTED_BUILTINS)
def test_builtin_loads_normalised_and_hashed(name):
    m = load_builtin(name)
    assert m.name == name
    assert load_builtin(name) is m  # cached
    info = {i["name"]: i for i in builtin_info()}[name]
    assert m.triangle_count == info["triangles"]
    assert len(m.vertices) == info["vertices"]
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    assert abs(np.linalg.norm(m.vertices, axis=1).max() - 1.0) <= 1e-9
    assert np.abs(m.vertices.min(axis=0) + m.vertices.max(axis=0)).max() <= 1e-9  # box centred
    assert m.radius > 0 and np.isfinite(m.center).all()
    data = (MESH_DIR / f"{name}.ply").read_bytes()
    assert m.content_hash == content_digest(data)
    meta = json.loads((MESH_DIR / "builtins.json").read_text())  # its sha256: of the file itself
    assert hashlib.sha256(data).hexdigest() == {e["name"]: e["sha256"] for e in meta["meshes"]}[name]
    assert load_mesh(data, "ply", name=name).content_hash == m.content_hash
    assert not m.vertices.flags.writeable and not m.faces.flags.writeable
    fn, areas = face_normals(m.vertices, m.faces)
    assert (areas > 0).all()  # no degenerate triangles shipped


def test_builtin_triangle_counts_and_closed_flags():
    counts = {n: load_builtin(n).triangle_count for n in EXPECTED_BUILTINS}
    assert 4000 <= counts["teapot"] <= 10000
    for k in range(7):
        assert counts[f"icosphere{k}"] == 20 * 4**k
        assert load_builtin(f"icosphere{k}").closed
    assert counts["cube"] == 12 and counts["apex"] == 8
    assert load_builtin("cube").closed and load_builtin("apex").closed
    assert not load_builtin("sheet").closed and not load_builtin("bump").closed
    assert not load_builtin("teapot").closed  # the spout and the lid seam are open
    assert sum((MESH_DIR / f"{n}.ply").stat().st_size for n in EXPECTED_BUILTINS) < 6_000_000


@pytest.mark.parametrize("name", ["teapot", "icosphere3", "cube", "apex"])
def test_builtin_outward(name):
    m = load_builtin(name)
    assert signed_volume(m) > 0
    fn, _ = face_normals(m.vertices, m.faces)
    centroids = m.vertices[m.faces].mean(axis=1)
    outward = np.einsum("ij,ij->i", fn, centroids - m.vertices.mean(axis=0)) > 0
    assert outward.mean() >= (0.75 if name == "teapot" else 0.999)


def test_teapot_is_y_up_and_welded():
    m = load_builtin("teapot")
    extent = m.vertices.max(axis=0) - m.vertices.min(axis=0)
    assert extent[0] > extent[1] > 0 and extent[2] > 0  # spout-to-handle along x, height along y
    # mirror-symmetric in z (Newell's data is symmetric in its y)
    mirrored = {tuple(r) for r in np.round(m.vertices * [1, 1, -1], 9)}
    assert mirrored == {tuple(r) for r in np.round(m.vertices, 9)}
    # welded: no two vertices closer than 1e-6, every edge used once or twice
    v = m.vertices
    d = ((v[:, None, :] - v[None, :, :]) ** 2).sum(-1)
    np.fill_diagonal(d, 1.0)
    assert d.min() > 1e-12
    edges = np.sort(np.concatenate([m.faces[:, [0, 1]], m.faces[:, [1, 2]], m.faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert counts.max() == 2 and (counts == 2).mean() > 0.95


def test_height_fields_face_up():
    for name in ("sheet", "bump"):
        fn, _ = face_normals(load_builtin(name).vertices, load_builtin(name).faces)
        assert (fn[:, 1] > 0).all()


@pytest.mark.parametrize("bad", ["nope", "../meshes/cube", "cube.ply", "/etc/passwd", "", "Cube"])
def test_unknown_builtin_is_404(bad):
    with pytest.raises(MeshError) as info:
        load_builtin(bad)
    assert info.value.status == 404
    assert "icosphere3" in str(info.value) and "\n" not in str(info.value)


# ---------------------------------------------------------------------------------- round trips


def _export(ref: trimesh.Trimesh, kind: str) -> tuple[bytes, str]:
    fresh = trimesh.Trimesh(ref.vertices.copy(), ref.faces.copy(), process=False)
    if kind == "stl_ascii":
        return trimesh.exchange.stl.export_stl_ascii(fresh).encode(), "stl"
    if kind == "obj":
        return trimesh.exchange.obj.export_obj(fresh, include_normals=False).encode(), "obj"
    data = fresh.export(file_type=kind)
    return (data.encode() if isinstance(data, str) else data), kind


@pytest.mark.parametrize("kind", ["stl", "stl_ascii", "obj", "ply", "off", "glb"])
def test_round_trip(kind, reference, tmp_path, caplog):
    expected = mesh_from_arrays(reference.vertices, reference.faces)
    data, ftype = _export(reference, kind)
    path = tmp_path / f"thing.{ftype}"
    path.write_bytes(data)
    with caplog.at_level(logging.DEBUG, logger="trimesh"):
        from_path = load_mesh(path)
        from_bytes = load_mesh(data, ftype)
        sniffed = load_mesh(data)
    assert "sparse" not in caplog.text  # trimesh's slow normals fallback never ran
    tol = 1e-6  # trimesh writes float32 (STL, PLY, GLB) or ~8 printed digits (OBJ, OFF)
    for m in (from_path, from_bytes, sniffed):
        assert m.triangle_count == len(reference.faces)
        assert len(m.vertices) == len(reference.vertices)  # STL: merged back to shared vertices
        assert m.closed
        assert_same_triangles(m.vertices, m.faces, expected.vertices, expected.faces, tol)
        assert_allclose(m.center, expected.center, atol=1e-5)
        assert abs(m.radius - expected.radius) <= 1e-5
        assert m.content_hash == content_digest(data)
    assert from_path.name == "thing" and from_bytes.name == "mesh"


def _scene() -> trimesh.Scene:
    scene = trimesh.Scene()
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    mirror[:3, 3] = [4.0, 0.0, 0.0]
    scene.add_geometry(trimesh.creation.box(), node_name="box", transform=mirror)
    turn = trimesh.transformations.rotation_matrix(0.7, [1.0, 1.0, 0.0])
    turn[:3, 3] = [0.0, 3.0, 0.0]
    scene.add_geometry(trimesh.creation.icosphere(1), node_name="ball", transform=turn)
    return scene


@pytest.mark.parametrize("ftype", ["glb", "gltf"])
def test_multi_geometry_scene_merged(ftype):
    scene = _scene()
    parts = [(np.asarray(g.vertices), np.asarray(g.faces)) for g in scene.dump()]
    vs = np.vstack([p[0] for p in parts])
    fs = np.vstack([parts[0][1], parts[1][1] + len(parts[0][0])])
    expected = mesh_from_arrays(vs, fs)
    if ftype == "glb":
        data = scene.export(file_type="glb")
    else:
        data = scene.export(file_type="gltf", embed_buffers=True)
    if isinstance(data, dict):
        data = data["model.gltf"]
    m = load_mesh(data, ftype)
    assert m.triangle_count == 12 + 80
    assert_allclose(m.center, expected.center, atol=1e-6)
    assert abs(m.radius - expected.radius) <= 1e-6
    assert m.closed and signed_volume(m) > 0  # the mirrored box keeps its outward winding
    assert abs(signed_volume(m) - signed_volume(expected)) <= 1e-5


def test_obj_with_several_objects_and_quads():
    obj = b"o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\no b\nv 5 5 5\nv 6 5 5\nv 6 6 5\nf 5 6 7\n"
    m = load_mesh(obj, "obj")
    assert m.triangle_count == 3
    assert_allclose(m.center * 2, [6.0, 6.0, 5.0])


def test_path_input_reads_the_siblings_it_names_and_nothing_else(tmp_path):
    files = _scene().export(file_type="gltf")  # model.gltf + external .bin buffers
    for name, blob in files.items():
        (tmp_path / name).write_bytes(blob)
    m = load_mesh(tmp_path / "model.gltf")
    assert m.triangle_count == 12 + 80 and m.materials is None
    with pytest.raises(MeshError) as info:  # the same document as bytes alone: self-contained only
        load_mesh(files["model.gltf"], "gltf")
    assert info.value.status == 422 and "external file" in str(info.value)
    # an OBJ's mtllib next to it is read; its texture map is not (never opened)
    (tmp_path / "m.mtl").write_text("newmtl x\nKd 1 0 0\nmap_Kd /etc/passwd\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nusemtl x\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with sandbox.guard(enforce=False) as seen:
        m = load_mesh(tmp_path / "m.obj")
    assert m.triangle_count == 1 and m.materials is not None and m.materials.names == ["x"]
    assert "textures are not sampled" in m.notes
    assert not [d for _, d in seen.violations if "passwd" in d]


# --------------------------------------------------------------------------------- bad inputs


def _stl_bytes() -> bytes:
    return trimesh.exchange.stl.export_stl(trimesh.creation.icosphere(1))


@pytest.mark.parametrize(
    "data, ftype, status",
    [
        (b"", "stl", 422),
        (b"", None, 422),
        (b"\x00\xff garbage \x13" * 40, None, 415),
        (b"\x00\xff garbage \x13" * 40, "stl", 422),
        (b"\x00\xff garbage \x13" * 40, "ply", 422),
        (b"\x00\xff garbage \x13" * 40, "off", 422),
        (b"\x00\xff garbage \x13" * 40, "glb", 422),
        (b"\x00\xff garbage \x13" * 40, "gltf", 422),
        (b"\x00\xff garbage \x13" * 40, "obj", 422),
        (b"glTF\x02\x00\x00\x00\xff\xff", None, 422),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "obj", 422),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "obj", 422),
        (b"v 0 0 nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "obj", 422),
        (b"v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "obj", 422),
        (b"v 1 2 3\nv 1 2 3\nv 1 2 3\nf 1 2 3\n", "obj", 422),
        (b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", "obj", 422),
        (b"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "off", 422),
        (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
         b"element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n", "ply", 422),
        (b"{\"asset\": {\"version\": \"2.0\"}, \"buffers\": [{\"uri\": \"https://example.com/x.bin\", "
         b"\"byteLength\": 12}]}", "gltf", 422),
        (b"v 0 0 0\n", "xyz", 415),
        (b"v 0 0 0\n", "3mf", 422),
        (b"PK\x03\x04 not a package", None, 415),
    ],
)
def test_bad_input_raises_mesh_error(data, ftype, status):
    with pytest.raises(MeshError) as info:
        load_mesh(data, ftype)
    assert info.value.status == status
    assert str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("cut", [1, 10, 49, 50, 1000])
def test_truncated_binary_stl(cut):
    data = _stl_bytes()
    with pytest.raises(MeshError) as info:
        load_mesh(data[:-cut], "stl")
    assert info.value.status == 422


def test_unknown_extension_and_missing_file(tmp_path):
    (tmp_path / "x.xyz").write_bytes(b"v 0 0 0\n")
    with pytest.raises(MeshError) as info:
        load_mesh(tmp_path / "x.xyz")
    assert info.value.status == 415
    with pytest.raises(MeshError) as info:
        load_mesh(tmp_path / "missing.stl")
    assert info.value.status == 422


def test_over_max_triangles_is_413(reference):
    data = _stl_bytes()
    blobs = [("stl", data), ("ply", _export(reference, "ply")[0]), ("obj", _export(reference, "obj")[0])]
    for ftype, blob in blobs:
        with pytest.raises(MeshError) as info:
            load_mesh(blob, ftype, max_triangles=10)
        assert info.value.status == 413
    with pytest.raises(MeshError) as info:
        mesh_from_arrays(np.eye(3), [[0, 1, 2]] * 11, max_triangles=10)
    assert info.value.status == 413


@pytest.mark.parametrize(
    "vertices, faces",
    [
        (np.zeros((0, 3)), np.zeros((0, 3), int)),
        (np.eye(3), np.zeros((0, 3), int)),
        (np.eye(3), [[0, 1, 3]]),
        (np.eye(3), [[0, 1, -1]]),
        (np.eye(3), [[0, 1, 2, 0]]),
        (np.eye(3), [[0, 1, 1.5]]),
        (np.eye(3), [["a", "b", "c"]]),
        ([[0, 0, 0], [1, 0, np.nan], [0, 1, 0]], [[0, 1, 2]]),
        ([[5, 5, 5]] * 3, [[0, 1, 2]]),
        (np.eye(2), [[0, 1, 1]]),
        (np.zeros((3, 2)), [[0, 1, 2]]),
        ([[0, 0, 0], [1, 0, np.inf], [0, 1, 0]], [[0, 1, 2]]),
    ],
)
def test_bad_arrays(vertices, faces):
    with pytest.raises(MeshError) as info:
        mesh_from_arrays(vertices, faces)
    assert info.value.status == 422


def test_mesh_from_arrays_keeps_degenerate_and_duplicates():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0], [2, 0, 0]], float)
    f = np.array([[0, 1, 2], [0, 1, 4], [2, 3, 1]])  # collinear face, face using a duplicate vertex
    m = mesh_from_arrays(v, f, name="d")
    assert m.triangle_count == 3 and len(m.vertices) == 5
    assert_allclose(m.to_normalized(v), m.vertices, atol=1e-15)
    assert m.content_hash == mesh_from_arrays(v, f).content_hash
    assert m.content_hash != mesh_from_arrays(v * 2, f).content_hash
    f.setflags(write=True)
    f[0, 0] = 0  # the caller's arrays are not frozen or shared
    assert f.flags.writeable


# ---------------------------------------------------------------------------------- normals


def test_face_normals_zero_area():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], float)
    fn, areas = face_normals(v, np.array([[0, 1, 2], [0, 1, 3], [1, 1, 1]]))
    assert_allclose(fn, [[0, 0, 1], [0, 0, 0], [0, 0, 0]], atol=0)
    assert_allclose(areas, [0.5, 0.0, 0.0], atol=1e-15)


def _reference_vertex_normal(m: Mesh, vertex: int, weighting: str) -> np.ndarray:
    total = np.zeros(3)
    for face in m.faces:
        if vertex not in face:
            continue
        p = m.vertices[face]
        c = np.cross(p[1] - p[0], p[2] - p[0])
        k = list(face).index(vertex)
        a, b = p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]
        weight = {"mean": 1.0, "area": 0.5 * np.linalg.norm(c),
                  "angle": np.arccos(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b))}[weighting]
        total += weight * c / np.linalg.norm(c)
    return unit(total)


@pytest.mark.parametrize("weighting", ["mean", "area", "angle"])
def test_apex_vertex_normals(weighting):
    m = load_builtin("apex")
    positions, normals, faces = vertex_normals(m, weighting=weighting)
    assert_allclose(positions, m.vertices, atol=0)
    assert np.array_equal(faces, m.faces)
    assert_unit_finite(normals)
    apex = int(np.argmax(m.vertices[:, 1]))
    around = [f for f in m.faces if apex in f]
    assert len(around) == 5
    fn, _ = face_normals(m.vertices, np.array(around))
    if weighting == "mean":  # the lecture: the normalised mean of the five face normals
        assert_allclose(normals[apex], unit(fn.mean(axis=0)), atol=1e-12)
    assert_allclose(normals[apex], [0.0, 1.0, 0.0], atol=1e-12)  # symmetric apex
    for vertex in range(len(m.vertices)):
        assert_allclose(normals[vertex], _reference_vertex_normal(m, vertex, weighting), atol=1e-12)


def test_weightings_differ_at_base_vertex():
    m = load_builtin("apex")
    results = [vertex_normals(m, weighting=w)[1] for w in ("mean", "area", "angle")]
    assert np.abs(results[0] - results[1]).max() > 1e-3
    assert np.abs(results[0] - results[2]).max() > 1e-3


def test_cube_crease_splits_and_smooth_gives_diagonals():
    cube = load_builtin("cube")
    positions, normals, faces = vertex_normals(cube, crease_angle=30.0)
    assert len(positions) == 24 and faces.shape == (12, 3)
    fn, _ = face_normals(positions, faces)
    for k in range(3):
        assert_allclose(normals[faces[:, k]], fn, atol=1e-12)  # hard edges stay hard
    assert_allclose(np.abs(positions), np.full((24, 3), 1 / np.sqrt(3)), atol=1e-12)
    assert_allclose(positions[faces], cube.vertices[cube.faces], atol=0)  # same triangles
    positions, normals, faces = vertex_normals(cube, weighting="angle")
    assert len(positions) == 8
    assert_allclose(normals, unit(cube.vertices), atol=1e-12)  # corner diagonals
    _, mean_normals, _ = vertex_normals(cube, weighting="mean")
    assert (np.einsum("ij,ij->i", mean_normals, unit(cube.vertices)) > 0.9).all()
    # 100 degrees > 90: every face at a corner averages with the others again
    _, wide, _ = vertex_normals(cube, weighting="angle", crease_angle=100.0)
    assert len(wide) == 8


def test_crease_on_smooth_sphere_does_not_split():
    m = load_builtin("icosphere3")
    positions, normals, faces = vertex_normals(m, crease_angle=40.0)
    assert len(positions) == len(m.vertices)
    assert_allclose(normals, vertex_normals(m)[1], atol=1e-12)
    assert_allclose(normals, unit(m.vertices), atol=1e-2)


def test_crease_with_many_faces_at_one_vertex():
    k = 5000  # a wavy fan: 5000 distinct normals around one vertex (bucketed, bounded cost)
    a = np.linspace(0, 2 * np.pi, k, endpoint=False)
    rim = np.column_stack([np.cos(a), np.sin(a), 0.3 * np.sin(7 * a)])
    faces = np.column_stack([np.zeros(k, int), 1 + np.arange(k), 1 + (np.arange(k) + 1) % k])
    fan = mesh_from_arrays(np.vstack([[0.0, 0.0, 1.0], rim]), faces)
    for angle in (1.0, 20.0):
        positions, normals, out_faces = vertex_normals(fan, crease_angle=angle)
        assert_unit_finite(normals)
        assert out_faces.shape == faces.shape and len(positions) >= len(fan.vertices)


def test_cancelling_and_degenerate_faces_give_finite_unit_normals():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 3, 3], [4, 4, 4], [5, 5, 5]], float)
    f = np.array([[0, 1, 2], [0, 2, 1], [3, 4, 5], [0, 0, 1]])  # opposite pair, collinear, repeated
    m = mesh_from_arrays(v, f)
    for weighting in ("mean", "area", "angle"):
        for crease in (None, 30.0, 179.0):
            _, normals, _ = vertex_normals(m, weighting=weighting, crease_angle=crease)
            assert_unit_finite(normals)
    _, normals, _ = vertex_normals(m)
    assert_allclose(np.abs(normals[:3, 2]), 1.0, atol=1e-12)  # fallback: an adjacent face normal
    assert_allclose(normals[3:], [[0, 0, 1]] * 3, atol=0)  # only degenerate faces: +z


OBJ_WITH_NORMALS = b"""v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0.5 0.5 1
vn 0 0 -1
vn 0.3 0.3 1
vn 0 -2 1
f 1//1 3//1 2//1
f 1//1 4//1 3//1
f 1//3 2//3 5//2
f 2//2 3//2 5//2
f 3//2 4//2 5//2
f 4//2 1//2 5//2
"""


def test_file_normals_used_unless_recompute():
    m = load_mesh(OBJ_WITH_NORMALS, "obj")
    assert m.normals is not None
    assert_unit_finite(m.normals)
    # merged only where position AND normal agree: 3 + 3 + 2 + 2 + 1 (position, normal) pairs
    assert len(m.vertices) == 11 and m.triangle_count == 6
    positions, normals, faces = vertex_normals(m)
    assert normals is m.normals and positions is m.vertices and faces is m.faces
    file_dirs = {tuple(np.round(n, 9)) for n in normals}
    assert file_dirs == {tuple(np.round(unit(np.array(n, float)), 9)) for n in
                         [(0, 0, -1), (0.3, 0.3, 1), (0, -2, 1)]}
    _, recomputed, _ = vertex_normals(m, recompute=True)
    assert_unit_finite(recomputed)
    assert np.abs(recomputed - normals).max() > 0.1
    _, creased, _ = vertex_normals(m, crease_angle=30.0)  # the file's normals win over a crease angle
    assert creased is m.normals
    _, creased, _ = vertex_normals(m, crease_angle=30.0, recompute=True)
    assert_unit_finite(creased)


def test_ply_normals_kept_and_invalid_ones_dropped(reference):
    good = trimesh.Trimesh(reference.vertices, reference.faces, vertex_normals=reference.vertices * 2,
                           process=False)
    m = load_mesh(good.export(file_type="ply"), "ply")
    assert m.normals is not None
    assert_allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-12)
    zero = np.zeros_like(reference.vertices)
    bad = trimesh.Trimesh(reference.vertices, reference.faces, vertex_normals=zero, process=False)
    assert load_mesh(bad.export(file_type="ply"), "ply").normals is None
    with pytest.raises(MeshError):
        mesh_from_arrays(reference.vertices, reference.faces, normals=zero)


def test_stl_loaded_without_file_normals():
    assert load_mesh(_stl_bytes(), "stl").normals is None


def test_vertex_normals_argument_checks():
    cube = load_builtin("cube")
    with pytest.raises(ValueError):
        vertex_normals(cube, weighting="median")
    with pytest.raises(ValueError):
        vertex_normals(cube, crease_angle=-1.0)
    with pytest.raises(ValueError):
        vertex_normals(cube, crease_angle=float("nan"))


coordinate = st.sampled_from([0.0, 1.0, -1.0, 0.5, 2.0, 1e-3, 1e3]) | st.floats(-10, 10, allow_nan=False)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    vertices=st.lists(st.tuples(coordinate, coordinate, coordinate), min_size=1, max_size=7),
    faces=st.lists(st.tuples(*[st.integers(-1, 7)] * 3), min_size=0, max_size=12),
    weighting=st.sampled_from(["mean", "area", "angle"]),
    crease=st.sampled_from([None, 0.0, 30.0, 89.0, 180.0]),
)
def test_property_random_arrays(vertices, faces, weighting, crease):
    try:
        m = mesh_from_arrays(np.array(vertices, float), np.array(faces, dtype=np.int64).reshape(-1, 3))
    except MeshError as exc:
        assert exc.status == 422
        return
    assert abs(np.linalg.norm(m.vertices, axis=1).max() - 1.0) <= 1e-9
    positions, normals, out_faces = vertex_normals(m, weighting=weighting, crease_angle=crease)
    assert_unit_finite(normals)
    assert np.isfinite(positions).all() and len(positions) == len(normals)
    assert out_faces.shape == m.faces.shape
    assert out_faces.min() >= 0 and out_faces.max() < len(positions)
    assert_allclose(positions[out_faces], m.vertices[m.faces], atol=0)


# --------------------------------------------------------------------------- numerical range


def _ply_double(v: np.ndarray, f: np.ndarray) -> bytes:
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty double x\n"
              f"property double y\nproperty double z\nelement face {len(f)}\n"
              "property list uchar int vertex_indices\nend_header\n")
    faces = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"], faces["i"] = 3, f
    return header.encode() + np.asarray(v, "<f8").tobytes() + faces.tobytes()


@pytest.mark.parametrize("offset, scale", [(1e7, 1.0), (1e7, 1e6), (0.0, 1e-6), (-1e7, 1e3), (0.0, 1e6)])
def test_far_and_tiny_meshes_normalise_like_the_origin(offset, scale):
    base = load_builtin("teapot")
    moved = base.vertices * scale + offset
    m = mesh_from_arrays(moved, base.faces)
    assert_allclose(m.vertices, base.vertices, rtol=0, atol=1e-6)
    assert abs(m.radius / scale - 1.0) <= 1e-6
    assert_allclose(m.to_normalized(moved[:10]), m.vertices[:10], atol=0)
    _, normals, _ = vertex_normals(m)
    assert_allclose(normals, vertex_normals(base)[1], atol=1e-5)
    # and through a file: a binary PLY of float64 (trimesh's exporter writes float32)
    loaded = load_mesh(_ply_double(moved, base.faces), "ply")
    assert_allclose(loaded.vertices, base.vertices, rtol=0, atol=1e-6)


def test_mesh_error_shape():
    e = MeshError("two\nlines", 415)
    assert str(e) == "two lines" and e.status == 415 and isinstance(e, ValueError)
    assert MeshError("x").status == 422
    assert FORMATS == ("stl", "obj", "ply", "off", "glb", "gltf", "3mf", "step", "stp", "iges", "igs", "brep")
