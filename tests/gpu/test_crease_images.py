"""The default crease angle on rendered images (issue 14, item 1, "hard edges").

A 12-triangle binary STL cube and a hex nut (a hexagonal prism with a 24-segment round bore, 120
triangles), both written here as STL bytes and read by the real loader (which merges the STL's
unshared corners into shared vertices), render with flat faces under two directional lights and an
infinite viewer with the default ``normals`` (the crease angle is not set), in Gouraud and in
Phong; ``crease_angle: null`` renders them pillowed; smooth spheres are unchanged by the default.

How a face is measured: the same scene shaded ``flat`` is the face map (one colour per face).
Pixels covered by a design face (the oracle's scanline rasteriser says which triangle covers
each pixel: the nut's bore facets belong to a curved surface the crease should smooth, so they
are left out) whose flat colour does not change within 2 px are grouped by that colour. A
group's *spread* is max - min over its pixels in the 8-bit output, worst channel, in levels.

Tolerances (256 x 256, 1 sample per pixel, so no pixel mixes two faces):
- default crease: every group's spread <= 2 levels, with at least 3 groups of >= 2000 pixels;
- ``crease_angle: null``: every such group's spread > 10 levels (pillowed: measured 113-191);
- ``crease_angle: null`` is the plain average: vertex normals equal to the normalised sum of the
  unit face normals around each vertex (1e-12), nothing split, and the GPU image matches the
  float64 oracle with the repository's rule (tests/imagecheck.py: |difference| <= 2/255 on
  >= 99.5 % of the pixels covered in both);
- smooth surfaces (the built-in icosphere4 and a noise-displaced "scanned" blob whose faces around
  any vertex are well within 43 degrees of each other): the default gives exactly the plain-average
  vertex normals and an 8-bit image within 1 level of the ``crease_angle: null`` one; a crease
  below the blob's largest angle does split it (the comparison can fail).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import pytest

from app.mesh import Mesh, load_builtin, load_mesh
from app.oracle import render_reference
from app.oracle.raster import rasterize_chunks, to_window
from app.pipeline import render_png
from app.plan import build_plan
from app.scene import Normals, Scene
from app.settings import DEFAULT_CREASE_ANGLE
from tests.imagecheck import compare_float

SIZE = 256
MODES = ["gouraud", "phong"]
FLAT_SPREAD = 2  # levels: a face is flat in the default render
PILLOWED = 10  # levels: every face is visibly shaded across with crease_angle null
SMOOTH_DIFF = 1  # levels: the default changes nothing on a smooth surface
EDGE_PX = 2  # pixels kept away from any colour change in the face map
BIG_GROUP = 2000  # pixels: a group that counts towards the "non-trivial" minimum
MIN_GROUPS = 3

STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attributes", "<u2")])
DEFAULT = object()  # leave ``normals`` out of the scene


# -- meshes, written as binary STL ---------------------------------------------------------------


def stl_bytes(triangles: np.ndarray) -> bytes:
    """A binary STL of (F, 3, 3) corners: 80-byte header, count, 50-byte records."""
    tri = np.asarray(triangles, dtype=np.float64)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    records = np.zeros(len(tri), dtype=STL_RECORD)
    records["normal"] = n / np.linalg.norm(n, axis=1)[:, None]
    records["corners"] = tri
    return b"facet crease test".ljust(80, b" ") + np.uint32(len(tri)).tobytes() + records.tobytes()


def _outward(tri: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The triangle wound so that its normal points along ``direction``."""
    n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
    return tri if np.dot(n, direction) > 0 else tri[[0, 2, 1]]


def cube_triangles() -> np.ndarray:
    """12 triangles, two per face of [-1, 1]^3, wound outwards."""
    tris = []
    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for side in (-1.0, 1.0):
            corners = []
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[u], p[v] = side, a, b
                corners.append(p)
            q = np.array(corners)
            out = np.zeros(3)
            out[axis] = side
            tris += [_outward(q[[0, 1, 2]], out), _outward(q[[0, 2, 3]], out)]
    return np.array(tris)


def nut_triangles(
    corner: float = 1.0, bore: float = 0.55, height: float = 0.8, segments: int = 24
) -> tuple[np.ndarray, np.ndarray]:
    """A hex nut (+Y up): hexagonal prism (corner radius ``corner``) with a round bore of
    ``segments`` sides; top and bottom annuli fanned between the hexagon and the circle.
    Returns (triangles (F, 3, 3), design (F,) bool: True for the caps and the six sides)."""
    per = segments // 6
    hexagon = [np.radians(60.0 * k) for k in range(6)]
    circle = [np.radians(360.0 * j / segments) for j in range(segments)]

    def point(radius: float, angle: float, y: float) -> np.ndarray:
        return np.array([radius * math.cos(angle), y, radius * math.sin(angle)])

    tris: list[np.ndarray] = []
    design: list[bool] = []
    for y in (height / 2, -height / 2):
        up = np.array([0.0, math.copysign(1.0, y), 0.0])
        for k in range(6):
            h0, h1 = point(corner, hexagon[k], y), point(corner, hexagon[(k + 1) % 6], y)
            c = [point(bore, circle[(per * k + j) % segments], y) for j in range(per + 1)]
            fan = [(h0, c[j], c[j + 1]) for j in range(per // 2)]
            fan += [(h1, c[j], c[j + 1]) for j in range(per // 2, per)]
            fan.append((h0, c[per // 2], h1))
            for t in fan:
                tris.append(_outward(np.array(t), up))
                design.append(True)

    def wall(radius: float, a0: float, a1: float, outwards: bool) -> None:
        q = np.array([point(radius, a0, -height / 2), point(radius, a1, -height / 2),
                      point(radius, a1, height / 2), point(radius, a0, height / 2)])
        mid = q.mean(axis=0)
        radial = np.array([mid[0], 0.0, mid[2]]) * (1.0 if outwards else -1.0)
        for t in (q[[0, 1, 2]], q[[0, 2, 3]]):
            tris.append(_outward(t, radial))
            design.append(outwards)

    for k in range(6):
        wall(corner, hexagon[k], hexagon[(k + 1) % 6], True)
    for j in range(segments):
        wall(bore, circle[j], circle[(j + 1) % segments], False)
    return np.array(tris), np.array(design)


def _noise(p: np.ndarray) -> np.ndarray:
    """A smooth, low-frequency scalar field on the unit sphere (sums of sines)."""
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    return (
        np.sin(3.1 * x + 0.3) * np.cos(2.7 * y - 0.2)
        + 0.7 * np.sin(4.3 * z + 1.1 + 1.9 * x)
        + 0.5 * np.sin(6.1 * y + 2.3 * z + 0.4)
    )


@functools.cache
def meshes() -> dict[str, tuple[Mesh, np.ndarray]]:
    """name -> (mesh loaded from STL bytes, design-face flags in the file's triangle order)."""
    cube = cube_triangles()
    nut, design = nut_triangles()
    sphere = load_builtin("icosphere4")
    v = sphere.vertices * (1.0 + 0.08 * _noise(sphere.vertices))[:, None]
    return {
        "cube": (load_mesh(stl_bytes(cube), "stl", name="cube"), np.ones(len(cube), dtype=bool)),
        "nut": (load_mesh(stl_bytes(nut), "stl", name="nut"), design),
        "blob": (load_mesh(stl_bytes(v[sphere.faces]), "stl", name="blob"), np.zeros(0, dtype=bool)),
    }


def smooth_mesh(name: str) -> Mesh:
    return load_builtin(name) if name.startswith("icosphere") else meshes()[name][0]


# -- scenes and measurements ---------------------------------------------------------------------


def scene(shading: str, crease: Any = DEFAULT) -> Scene:
    data: dict[str, Any] = {
        "shading": shading,
        "viewer": "infinite",
        "camera": {"azimuth": 35.0, "elevation": 30.0},
        "lights": [
            {"type": "directional", "direction": (-0.4, 0.8, 0.6), "color": (0.8, 0.7, 0.6)},
            {"type": "directional", "direction": (0.7, 0.3, 0.5), "color": (0.3, 0.4, 0.6)},
        ],
        "material": {"ka": 0.15, "kd": 0.7, "ks": 0.3, "m": 11.0, "source": "scene"},
        "output": {"width": SIZE, "height": SIZE, "samples": 1},
    }
    if crease is not DEFAULT:
        data["normals"] = {"crease_angle": crease}
    return Scene.model_validate(data)


def image8(renderer, sc: Scene, mesh: Mesh) -> np.ndarray:
    """The product's 8-bit RGB output (the pipeline behind Renderer.render / the CLI / HTTP)."""
    pixels = render_png(renderer, sc, mesh).to_numpy()
    assert pixels.shape == (SIZE, SIZE, 3)
    return pixels.astype(np.int64)


def triangle_map(sc: Scene, mesh: Mesh) -> np.ndarray:
    """(H, W) index of the triangle covering each pixel (-1: none), top row first, from the
    oracle's scanline rasteriser with the renderer's view."""
    view = build_plan(sc, mesh).view
    win = to_window(view, mesh.vertices)[0][mesh.faces]
    _, _, winner = rasterize_chunks(win, np.zeros((len(mesh.faces), 3, 1)), SIZE, SIZE)
    return winner.reshape(SIZE, SIZE)[::-1]


def steady(flat: np.ndarray, radius: int = EDGE_PX) -> np.ndarray:
    """Pixels whose flat colour is the same everywhere within ``radius`` px (image border: a change)."""
    padded = np.pad(flat, ((radius, radius), (radius, radius), (0, 0)), constant_values=-1)
    keep = np.ones(flat.shape[:2], dtype=bool)
    for dy in range(2 * radius + 1):
        for dx in range(2 * radius + 1):
            keep &= (padded[dy : dy + SIZE, dx : dx + SIZE] == flat).all(axis=2)
    return keep


@functools.cache
def face_groups(renderer, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(pixel mask, group key per masked pixel): design-face pixels >= EDGE_PX from any colour
    change in the flat face map, keyed by their flat colour."""
    mesh, design = meshes()[name]
    flat_scene = scene("flat")
    flat = image8(renderer, flat_scene, mesh)
    tri = triangle_map(flat_scene, mesh)
    on_design = (tri >= 0) & design[np.maximum(tri, 0)]
    mask = steady(flat) & on_design
    keys = flat[mask] @ np.array([1 << 16, 1 << 8, 1])
    return mask, keys


def spreads(renderer, name: str, image: np.ndarray) -> list[tuple[int, int]]:
    """(pixels, spread in levels) of every face group, largest group first."""
    mask, keys = face_groups(renderer, name)
    values = image[mask]
    out = []
    for key in np.unique(keys):
        group = values[keys == key]
        out.append((len(group), int((group.max(axis=0) - group.min(axis=0)).max())))
    return sorted(out, reverse=True)


# -- the meshes are what they claim ----------------------------------------------------------------


def _signed_volume(mesh: Mesh) -> float:
    p = mesh.vertices[mesh.faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


@pytest.mark.parametrize(("name", "triangles", "vertices"), [("cube", 12, 8), ("nut", 120, 60)])
def test_stl_meshes_are_merged_closed_and_outward(name: str, triangles: int, vertices: int) -> None:
    mesh, design = meshes()[name]
    assert mesh.normals is None  # binary STL: normals are computed, so the crease applies
    assert mesh.triangle_count == triangles
    assert len(mesh.vertices) == vertices  # the loader merged the STL's 3 corners per facet
    assert mesh.closed
    assert _signed_volume(mesh) > 0.0
    assert design.shape == (triangles,)


def test_the_default_crease_is_set() -> None:
    assert scene("phong").normals.crease_angle == DEFAULT_CREASE_ANGLE
    assert DEFAULT_CREASE_ANGLE == 43.0


def plain_average(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The lecture's vertex normals, computed here: the normalised sum of the unit normals of the
    faces around each vertex (vertices no face uses: NaN)."""
    p = vertices[faces]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    fn /= np.linalg.norm(fn, axis=1)[:, None]
    total = np.zeros_like(vertices)
    np.add.at(total, faces.ravel(), np.repeat(fn, 3, axis=0))
    with np.errstate(invalid="ignore"):
        return total / np.linalg.norm(total, axis=1)[:, None]


# -- hard edges: flat faces by default, pillowed with crease_angle null ----------------------------


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ["cube", "nut"])
def test_default_crease_renders_flat_faces(renderer, name: str, mode: str) -> None:
    mesh, _ = meshes()[name]
    groups = spreads(renderer, name, image8(renderer, scene(mode), mesh))
    big = [g for g in groups if g[0] >= BIG_GROUP]
    assert len(big) >= MIN_GROUPS, f"{name} {mode}: too few faces measured: {groups}"
    worst = max(spread for _, spread in groups)
    assert worst <= FLAT_SPREAD, f"{name} {mode}: face spreads (pixels, levels) {groups}"


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ["cube", "nut"])
def test_crease_null_renders_pillowed_faces(renderer, name: str, mode: str) -> None:
    mesh, _ = meshes()[name]
    groups = spreads(renderer, name, image8(renderer, scene(mode, None), mesh))
    big = [g for g in groups if g[0] >= BIG_GROUP]
    assert len(big) >= MIN_GROUPS, f"{name} {mode}: too few faces measured: {groups}"
    least = min(spread for _, spread in big)
    assert least > PILLOWED, f"{name} {mode}: face spreads (pixels, levels) {groups}"


def test_nut_bore_stays_smooth_by_default() -> None:
    """The 24-gon bore (15 degrees between facets) is one smooth surface at the default: every
    bore corner gets the plain average of the bore triangles around its vertex (none of the caps',
    none split off), a horizontal normal."""
    mesh, design = meshes()["nut"]
    normals = mesh.vertex_normals(Normals())
    bore = mesh.faces[~design]
    expected = plain_average(mesh.vertices, bore)[bore].reshape(-1, 3)
    used = normals.normals[normals.faces[~design]].reshape(-1, 3)
    assert np.abs(used - expected).max() <= 1e-12
    assert np.abs(used[:, 1]).max() <= 1e-12


# -- crease_angle null is the old image -------------------------------------------------------------


@pytest.mark.parametrize("name", ["cube", "nut"])
def test_crease_null_normals_are_the_plain_average(name: str) -> None:
    mesh, _ = meshes()[name]
    normals = mesh.vertex_normals(scene("phong", None).normals)
    assert np.array_equal(normals.positions, mesh.vertices)
    assert np.array_equal(normals.faces, mesh.faces)
    assert np.abs(normals.normals - plain_average(mesh.vertices, mesh.faces)).max() <= 1e-12
    split = mesh.vertex_normals(Normals())
    assert len(split.positions) > len(mesh.vertices)  # the default does split these hard edges


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ["cube", "nut"])
def test_crease_null_matches_the_oracle(renderer, name: str, mode: str) -> None:
    mesh, _ = meshes()[name]
    sc = scene(mode, None)
    frame = renderer.render(sc, mesh)
    ref = render_reference(sc, mesh)
    compare_float(f"crease-null-{name}-{mode}", frame.rgb, frame.alpha, ref.rgb, ref.alpha)


# -- smooth surfaces stay smooth ---------------------------------------------------------------------


def max_fan_angle(mesh: Mesh) -> float:
    """Degrees: the largest angle between two faces that share a vertex (what the crease compares)."""
    fn, _ = mesh.face_normals
    cv = mesh.faces.ravel()
    order = np.argsort(cv, kind="stable")
    vertex, face = cv[order], np.repeat(np.arange(len(mesh.faces)), 3)[order]
    starts = np.flatnonzero(np.r_[True, vertex[1:] != vertex[:-1]])
    worst = 1.0
    for fan in np.split(face, starts[1:]):
        n = fn[fan]
        worst = min(worst, float((n @ n.T).min()))
    return math.degrees(math.acos(max(-1.0, min(1.0, worst))))


@pytest.mark.parametrize("name", ["icosphere4", "blob"])
def test_smooth_surfaces_are_under_the_crease(name: str) -> None:
    mesh = smooth_mesh(name)
    assert mesh.normals is None
    assert mesh.closed
    assert max_fan_angle(mesh) < 0.75 * DEFAULT_CREASE_ANGLE


def test_blob_is_bumpy() -> None:
    """The blob is no sphere: its normals leave the radial direction and its faces fold more."""
    blob = smooth_mesh("blob")
    sphere = load_builtin("icosphere4")
    normals = blob.vertex_normals(Normals(crease_angle=None)).normals
    radial = blob.vertices / np.linalg.norm(blob.vertices, axis=1)[:, None]
    tilt = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", normals, radial), -1.0, 1.0)))
    assert tilt.max() > 15.0
    assert max_fan_angle(blob) > 2.0 * max_fan_angle(sphere)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ["icosphere4", "blob"])
def test_default_crease_leaves_smooth_surfaces_unchanged(renderer, name: str, mode: str) -> None:
    mesh = smooth_mesh(name)
    default = mesh.vertex_normals(scene(mode).normals)
    plain = mesh.vertex_normals(scene(mode, None).normals)
    assert np.array_equal(default.positions, plain.positions)
    assert np.array_equal(default.faces, plain.faces)
    assert np.array_equal(default.normals, plain.normals)
    a = image8(renderer, scene(mode), mesh)
    b = image8(renderer, scene(mode, None), mesh)
    assert (a.max(axis=2) > 0).sum() > 0.25 * SIZE * SIZE  # the surface fills the view
    assert np.abs(a - b).max() <= SMOOTH_DIFF


def test_a_crease_below_the_blob_angles_does_change_it(renderer) -> None:
    """The comparison above can fail: a crease under the blob's largest fan angle splits vertices
    and changes the image by more than SMOOTH_DIFF."""
    mesh = smooth_mesh("blob")
    crease = 0.5 * max_fan_angle(mesh)
    split = mesh.vertex_normals(Normals(crease_angle=crease))
    assert len(split.positions) > len(mesh.vertices)
    a = image8(renderer, scene("phong", crease), mesh)
    b = image8(renderer, scene("phong", None), mesh)
    assert np.abs(a - b).max() > SMOOTH_DIFF
