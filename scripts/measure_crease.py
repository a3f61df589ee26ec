"""Measure which default ``normals.crease_angle`` keeps CAD faces flat and organic surfaces smooth
(issue 14, item 1; results in docs/crease-angle.md).

Every mesh of a corpus (CORPUS/cad, CORPUS/organic) is rendered with the real GL renderer for each
crease angle, shading (phong, gouraud) and weighting (angle, mean, area), under one directional
light with an infinite viewer, normals recomputed, one sample per pixel. Measured:

- CAD, the flat-face criterion of the issue's acceptance: visible planar regions (faces within
  --coplanar degrees of a seed face's normal and on its plane; one screen-connected patch of at
  least --min-pixels pixels each) come from a per-pixel face id map (the oracle's scanline
  rasteriser with the renderer's own view). Each region's mask is eroded by --erode pixels and the
  spread (max - min, 8-bit levels, worst channel) of the pixels inside is taken. A region's
  *neighbour angle* is the smallest angle between its plane and a non-coplanar face touching it at
  a vertex: a crease angle below it keeps the region exactly flat. Regions with a neighbour angle
  >= --design-angle (or covering >= 5 % of the mesh's area) count as *design faces* that must stay
  flat; the others are facets of a tessellated curved surface (a hole, a thread, a boss) that a
  good crease smooths: "facets flat" counts those (facing the light, and shaded with a gradient by
  the None render) that the crease leaves flat (spread <= 2), i.e. still faceted.
- All meshes: the RMSE (8-bit levels, covered pixels) against the crease=None render (the lecture's
  plain average); the fraction of vertices split; "facet%": of the pixel pairs straddling a mesh
  edge, the share whose intensity jump exceeds the None render's jump by >= 3 levels (hard edges
  or facets the crease made); for files with their own normals, the RMSE against those.

Two crease methods: "fan" is Facet's own (app.mesh.normals: a corner averages the faces around its
vertex within the angle of its own face); "edge" is the VTK/Blender rule, computed here for
comparison (edges whose dihedral exceeds the angle are sharp; a corner averages the faces of its
vertex reachable across smooth edges), rendered through mesh normals.

Usage: .venv/bin/python scripts/measure_crease.py CORPUS OUT [--sheets DIR] [--angles None,10,...]
Writes OUT/crease.csv (a row per mesh/method/shading/weighting/angle), OUT/crease.json (the rows,
the summary, the meshes and their planar regions) and per mesh a contact sheet (SHEETS/kind-name.png)
and a one-row half-size strip (kind-name.strip.png); prints the summary table.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app import Renderer, Scene, load_mesh  # noqa: E402
from app.bench._common import erode  # noqa: E402
from app.mesh import Mesh, mesh_from_arrays  # noqa: E402
from app.oracle.raster import rasterize_chunks, to_window  # noqa: E402
from app.plan import build_plan  # noqa: E402
from app.scene import Normals  # noqa: E402

ANGLES: list[float | None] = [None, 10, 20, 30, 35, 40, 42, 43, 44, 45, 60, 75, 90]
FORMATS = {".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".3mf"}
BASE_LIGHT = np.array([-0.4, 0.6, 0.7])  # the scene default, relative to the default camera (az 30)
MATERIAL = {"ka": 0.15, "kd": 0.7, "ks": 0.3, "m": 11.0, "diffuse_color": (0.8, 0.8, 0.8), "source": "scene"}
FACET_LEVELS = 3.0  # excess jump across a mesh edge that counts as a hard edge / facet
FLAT_LEVELS = 2.0  # the acceptance: per-face spread within 2 levels
BIG_REGION = 0.05  # a planar region with this share of the mesh's area is a design face


# ---------------------------------------------------------------- scenes and face ids


def light_for(azimuth: float) -> list[float]:
    """The default light turned with the camera, so each view is lit from the front-left-top."""
    t = math.radians(azimuth - 30.0)
    c, s = math.cos(t), math.sin(t)
    x, y, z = BASE_LIGHT
    return [float(c * x + s * z), float(y), float(-s * x + c * z)]


def make_scene(
    view: tuple[float, float], size: int, shading: str, normals: dict[str, Any], samples: int = 1
) -> Scene:
    """One sample per pixel by default: the pixel centres the face id map uses, so a hole or slit
    narrower than a pixel cannot darken a face's interior through MSAA."""
    azimuth, elevation = view
    return Scene.model_validate(
        {
            "shading": shading,
            "viewer": "infinite",
            "material": MATERIAL,
            "ambient": (1.0, 1.0, 1.0),
            "lights": [{"type": "directional", "direction": light_for(azimuth)}],
            "camera": {"azimuth": azimuth, "elevation": elevation},
            "output": {"width": size, "height": size, "samples": samples},
            "normals": normals,
        }
    )


def face_id_map(scene: Scene, mesh: Mesh) -> np.ndarray:
    """(H, W) index of the triangle that wins each pixel (-1: background), top row first: the
    oracle's rasteriser with the renderer's own view (app.plan.build_plan)."""
    plan = build_plan(scene, mesh)
    w, h = plan.output.width, plan.output.height
    win = to_window(plan.view, mesh.vertices)[0][mesh.faces]
    _, _, winner = rasterize_chunks(win, np.zeros((len(mesh.faces), 3, 1)), w, h)
    return winner.reshape(h, w)[::-1]


# ---------------------------------------------------------------- pixel masks (numpy only)


def components(mask: np.ndarray) -> list[np.ndarray]:
    """4-connected components of a boolean mask (min-label propagation)."""
    h, w = mask.shape
    big = h * w + 1
    lab = np.where(mask, np.arange(h * w).reshape(h, w), big)
    while True:
        p = np.pad(lab, 1, constant_values=big)
        new = np.minimum.reduce([lab, p[:-2, 1:-1], p[2:, 1:-1], p[1:-1, :-2], p[1:-1, 2:]])
        new = np.where(mask, new, big)
        if np.array_equal(new, lab):
            break
        lab = new
    return [lab == value for value in np.unique(lab[mask])]


# ---------------------------------------------------------------- mesh topology


def edge_pairs_of_faces(mesh: Mesh) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Face pairs (a, b) sharing an edge (consecutive faces around a non-manifold edge), the
    edge's vertices (u, v) as (n, 2), and whether the two faces traverse it the same way
    (inconsistent winding)."""
    f = mesh.faces
    directed = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], 1).reshape(-1, 2)
    und = np.sort(directed, axis=1)
    fid = np.repeat(np.arange(len(f)), 3)
    order = np.lexsort((und[:, 1], und[:, 0]))
    und, fid, directed = und[order], fid[order], directed[order]
    same = (und[1:] == und[:-1]).all(1)
    a, b = fid[:-1][same], fid[1:][same]
    wrong = (directed[:-1][same] == directed[1:][same]).all(1)
    return a, b, und[:-1][same], wrong


def corner_weights(mesh: Mesh, weighting: str) -> np.ndarray:
    """(F, 3) weight of each face at each corner (as app.mesh.normals weighs them)."""
    v, f = mesh.vertices, mesh.faces
    fn, areas = mesh.face_normals
    ok = areas > 0
    if weighting == "mean":
        return np.repeat(ok.astype(float)[:, None], 3, axis=1)
    if weighting == "area":
        return np.repeat(areas[:, None], 3, axis=1)
    p = v[f]
    out = np.zeros(f.shape)
    for k in range(3):
        e1, e2 = p[:, (k + 1) % 3] - p[:, k], p[:, (k + 2) % 3] - p[:, k]
        out[:, k] = np.arctan2(np.linalg.norm(np.cross(e1, e2), axis=1), np.einsum("ij,ij->i", e1, e2))
    return np.where(ok[:, None], out, 0.0)


def edge_crease_mesh(mesh: Mesh, weighting: str, angle: float) -> Mesh:
    """The VTK/Blender rule: an edge is sharp when its dihedral exceeds ``angle``; the corners of a
    vertex joined across smooth edges share one normal (their faces' weighted average)."""
    f = mesh.faces
    fn, _ = mesh.face_normals
    a, b, uv, _ = edge_pairs_of_faces(mesh)
    smooth = np.einsum("ij,ij->i", fn[a], fn[b]) >= math.cos(math.radians(angle)) - 1e-12
    a, b, uv = a[smooth], b[smooth], uv[smooth]
    corner = lambda face, vert: 3 * face + np.argmax(f[face] == vert[:, None], axis=1)  # noqa: E731
    links = [(corner(a, uv[:, k]), corner(b, uv[:, k])) for k in (0, 1)]
    i = np.concatenate([x for x, _ in links])
    j = np.concatenate([y for _, y in links])
    label = np.arange(3 * len(f))
    while True:  # union by minimum label, with pointer jumping
        low = np.minimum(label[i], label[j])
        new = label.copy()
        np.minimum.at(new, i, low)
        np.minimum.at(new, j, low)
        new = new[new]
        if np.array_equal(new, label):
            break
        label = new
    first, group = np.unique(label, return_inverse=True)
    w = corner_weights(mesh, weighting).ravel()
    cfn = np.repeat(fn, 3, axis=0)
    sums = np.stack([np.bincount(group, weights=cfn[:, k] * w, minlength=len(first)) for k in range(3)], 1)
    length = np.linalg.norm(sums, axis=1)
    fallback = cfn[first]
    fallback[np.linalg.norm(fallback, axis=1) == 0] = (0.0, 0.0, 1.0)
    normals = np.where((length > 1e-12)[:, None], sums / np.maximum(length, 1e-300)[:, None], fallback)
    positions = mesh.vertices[f.ravel()[first]]
    return mesh_from_arrays(
        positions, group.reshape(-1, 3), name=f"{mesh.name}-edge{angle:g}", normals=normals
    )


# ---------------------------------------------------------------- planar regions


def planar_regions(
    mesh: Mesh, ids: np.ndarray, eye: np.ndarray, light: np.ndarray, args: argparse.Namespace
) -> list[dict[str, Any]]:
    """The visible planar regions: interior mask, neighbour angle, share of the mesh's area, lit."""
    fn, areas = mesh.face_normals
    centroid = mesh.vertices[mesh.faces].mean(axis=1)
    # orient towards the eye (lighting is two-sided: a face wound the wrong way looks the same)
    flip = np.where(np.einsum("ij,ij->i", fn, eye - centroid) < 0, -1.0, 1.0)
    n = fn * flip[:, None]
    d = np.einsum("ij,ij->i", n, centroid)
    counts = np.bincount(ids[ids >= 0], minlength=len(fn))
    visible = np.flatnonzero((counts > 0) & (areas > 0))
    visible = visible[np.argsort(-counts[visible], kind="stable")]
    cos_t = math.cos(math.radians(args.coplanar))
    free = np.ones(len(visible), bool)
    remaining = int(counts[visible].sum())
    regions = []
    for k in range(len(visible)):
        if remaining < args.min_pixels:
            break
        if not free[k]:
            continue
        seed = visible[k]
        cand = visible[free]
        member = (n[cand] @ n[seed] >= cos_t) & (np.abs(d[cand] - d[seed]) <= 2e-3)
        chosen = cand[member]
        free[np.flatnonzero(free)[member]] = False
        remaining -= int(counts[chosen].sum())
        if counts[chosen].sum() < args.min_pixels:
            continue
        lookup = np.zeros(len(fn) + 1, bool)
        lookup[chosen] = True
        for part in components(lookup[ids]):  # ids == -1 reads lookup[-1], which is False
            inner = erode(part, args.erode)
            if part.sum() >= args.min_pixels and inner.sum() >= 20:
                region = describe_region(mesh, fn, areas, ids, part, inner, args)
                region["lit"] = bool(n[seed] @ light > 0.05)  # facing the light (else flat anyway)
                regions.append(region)
    return regions


def describe_region(mesh, fn, areas, ids, part, inner, args) -> dict[str, Any]:
    faces = np.unique(ids[part])
    n0 = fn[faces[np.argmax(areas[faces])]]
    # the whole plane (hidden parts included): faces touching these faces' vertices within 1 deg
    touch = np.isin(mesh.faces, np.unique(mesh.faces[faces])).any(axis=1)
    turn = np.degrees(np.arccos(np.clip(fn[touch] @ n0, -1.0, 1.0)))
    neighbour = float(turn[turn > args.coplanar].min()) if (turn > args.coplanar).any() else 180.0
    plane = np.flatnonzero(touch)[turn <= args.coplanar]
    share = float(areas[plane].sum() / areas.sum())
    design = neighbour >= args.design_angle or share >= BIG_REGION
    return {
        "mask": inner,
        "pixels": int(part.sum()),
        "neighbour_angle": round(neighbour, 2),
        "area_share": round(share, 4),
        "design": bool(design),
    }


def screen_edge_pairs(
    ids: np.ndarray, a: np.ndarray, b: np.ndarray, nfaces: int
) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices (p, q) of adjacent pixels won by two different, edge-adjacent faces."""
    h, w = ids.shape
    flat = ids.ravel()
    idx = np.arange(h * w).reshape(h, w)
    p = np.concatenate([idx[:, :-1].ravel(), idx[:-1, :].ravel()])
    q = np.concatenate([idx[:, 1:].ravel(), idx[1:, :].ravel()])
    fa, fb = flat[p], flat[q]
    keep = (fa >= 0) & (fb >= 0) & (fa != fb)
    p, q, fa, fb = p[keep], q[keep], fa[keep], fb[keep]
    adjacency = np.unique(np.minimum(a, b) * nfaces + np.maximum(a, b))
    on_edge = np.isin(np.minimum(fa, fb) * nfaces + np.maximum(fa, fb), adjacency)
    return p[on_edge], q[on_edge]


# ---------------------------------------------------------------- one mesh


def normals_for(method: str, weighting: str, angle: float | None) -> dict[str, Any]:
    if method == "edge" and angle is not None:
        return {"crease_angle": None, "recompute": False}  # the mesh carries the normals
    return {"weighting": weighting, "crease_angle": angle, "recompute": True}


def split_of(mesh: Mesh, drawn: Mesh, method: str, weighting: str, angle: float | None) -> float:
    if angle is None:
        return 0.0
    if method == "edge":
        return len(drawn.vertices) / len(mesh.vertices) - 1.0
    vn = mesh.vertex_normals(Normals(weighting=weighting, crease_angle=angle, recompute=True))  # type: ignore[arg-type]
    return len(vn.positions) / len(mesh.vertices) - 1.0


class Views:
    """Per view: the face id map, the planar regions and the mesh-edge pixel pairs."""

    def __init__(self, mesh: Mesh, kind: str, args: argparse.Namespace):
        a, b, _, wrong = edge_pairs_of_faces(mesh)
        self.inconsistent = int(wrong.sum())
        self.items = []
        for view in args.views if kind == "cad" else args.views[:1]:
            probe = make_scene(view, args.size, "phong", normals_for("fan", "angle", None))
            ids = face_id_map(probe, mesh)
            eye = build_plan(probe, mesh).view.eye
            light = np.array(light_for(view[0])) / np.linalg.norm(light_for(view[0]))
            regions = planar_regions(mesh, ids, eye, light, args) if kind == "cad" else []
            self.items.append((view, ids, regions, screen_edge_pairs(ids, a, b, len(mesh.faces))))


def measure_image(img, base, ids, regions, pairs, spreads) -> tuple[float, int, int, int]:
    for r in regions:
        px = img[r["mask"]]
        spreads.append((r, float((px.max(axis=0) - px.min(axis=0)).max())))
    cov = ids >= 0
    diff = img[cov] - base[cov]
    p, q = pairs
    fi, fb = img.reshape(-1, 3), base.reshape(-1, 3)
    jump = np.abs(fi[p] - fi[q]).max(axis=1) - np.abs(fb[p] - fb[q]).max(axis=1)
    return float((diff**2).sum()), diff.size, int((jump >= FACET_LEVELS).sum()), len(p)


def cad_columns(spreads: list[tuple[dict, float]], base: list[float]) -> dict[str, Any]:
    """Design faces: their spreads. Facets (lit ones that the None render shades with a gradient,
    so smoothing reaches them): how many the crease leaves flat, i.e. still faceted."""
    design = [s for r, s in spreads if r["design"]]
    facets = [
        s
        for (r, s), s0 in zip(spreads, base, strict=True)
        if not r["design"] and r["lit"] and s0 > FLAT_LEVELS
    ]
    return {
        "design_regions": len(design),
        "design_worst": max(design) if design else "",
        "design_median": float(np.median(design)) if design else "",
        "design_flat": sum(s <= FLAT_LEVELS for s in design),
        "facet_regions": len(facets),
        "facets_still_flat": sum(s <= FLAT_LEVELS for s in facets),
    }


def render_all(
    renderer: Renderer, mesh: Mesh, views: Views, args: argparse.Namespace, rows_of, tiles
) -> None:
    file_base: dict[int, np.ndarray] = {}
    if mesh.normals is not None:
        for v, (view, *_rest) in enumerate(views.items):
            scene = make_scene(
                view, args.size, "phong", {"crease_angle": None, "recompute": False}, args.samples
            )
            file_base[v] = renderer.render(mesh, scene).to_numpy()[..., :3].astype(np.float64)
    for method in args.methods:
        for shading in args.shadings:
            for weighting in args.weightings:
                base: dict[int, np.ndarray] = {}
                base_spreads: list[float] = []
                for angle in args.angles:
                    drawn = (
                        edge_crease_mesh(mesh, weighting, angle)
                        if method == "edge" and angle is not None
                        else mesh
                    )
                    spreads: list[tuple[dict, float]] = []
                    sq, npx, facet, nedge, sq_file, n_file = 0.0, 0, 0, 0, 0.0, 0
                    for v, (view, ids, regions, pairs) in enumerate(views.items):
                        scene = make_scene(
                            view, args.size, shading, normals_for(method, weighting, angle), args.samples
                        )
                        img = renderer.render(drawn, scene).to_numpy()[..., :3].astype(np.float64)
                        tiles[(method, shading, weighting, angle, v)] = img.astype(np.uint8)
                        base.setdefault(v, img)
                        s, n, fc, ne = measure_image(img, base[v], ids, regions, pairs, spreads)
                        sq, npx, facet, nedge = sq + s, npx + n, facet + fc, nedge + ne
                        if v in file_base and shading == "phong":
                            cov = ids >= 0
                            sq_file += float(((img[cov] - file_base[v][cov]) ** 2).sum())
                            n_file += int(cov.sum()) * 3
                    row = {
                        "method": method,
                        "shading": shading,
                        "weighting": weighting,
                        "angle": "None" if angle is None else angle,
                        "rmse_vs_none": math.sqrt(sq / max(npx, 1)),
                        "rmse_vs_file": math.sqrt(sq_file / n_file) if n_file else "",
                        "split_fraction": split_of(mesh, drawn, method, weighting, angle),
                        "facet_pct": 100.0 * facet / max(nedge, 1),
                    }
                    if angle is None:
                        base_spreads = [sp for _, sp in spreads]
                    row.update(cad_columns(spreads, base_spreads))
                    rows_of(row, spreads)


def measure_mesh(
    renderer: Renderer, path: Path, kind: str, args: argparse.Namespace
) -> tuple[list[dict], dict]:
    mesh = load_mesh(path)
    views = Views(mesh, kind, args)
    regions = [r for _, _, rs, _ in views.items for r in rs]
    for k, r in enumerate(regions):
        r["id"] = k
        r["spreads"] = {}
    rows: list[dict] = []
    tiles: dict = {}

    def record(row: dict, spreads: list[tuple[dict, float]]) -> None:
        rows.append({"mesh": path.name, "kind": kind, "triangles": mesh.triangle_count, **row})
        if row["shading"] == "phong" and row["weighting"] == "angle":
            for r, s in spreads:
                r["spreads"][f"{row['method']}:{row['angle']}"] = s

    render_all(renderer, mesh, views, args, record, tiles)
    info = {
        "mesh": path.name,
        "kind": kind,
        "triangles": mesh.triangle_count,
        "vertices": len(mesh.vertices),
        "closed": bool(mesh.closed),
        "file_normals": mesh.normals is not None,
        "degenerate_faces": int((mesh.face_normals[1] == 0).sum()),
        "inconsistent_winding_edges": views.inconsistent,
        "regions": [{k: v for k, v in r.items() if k != "mask"} for r in regions],
    }
    write_sheet(tiles, path, kind, args)
    return rows, info


# ---------------------------------------------------------------- contact sheets


def write_sheet(tiles: dict, path: Path, kind: str, args: argparse.Namespace) -> None:
    """Columns: the angles. Rows: fan phong/angle, fan phong/mean, fan phong/area, fan
    gouraud/angle, edge phong/angle and, for CAD, fan phong/angle from the second view. Also a
    one-row strip (fan phong/angle) at half size for the docs (``*.strip.png``)."""
    specs = [
        ("fan", "phong", "angle", 0),
        ("fan", "phong", "mean", 0),
        ("fan", "phong", "area", 0),
        ("fan", "gouraud", "angle", 0),
        ("edge", "phong", "angle", 0),
        ("fan", "phong", "angle", 1),
    ]
    specs = [s for s in specs if (*s[:3], args.angles[0], s[3]) in tiles]
    stem = args.sheets / f"{kind}-{path.stem}"
    compose(tiles, specs, args.angles, args.size).save(stem.with_suffix(".png"), optimize=True)
    compose(tiles, specs[:1], args.angles, args.size // 2).save(stem.with_suffix(".strip.png"), optimize=True)


def compose(tiles: dict, specs: list[tuple], angles: list[float | None], size: int) -> Image.Image:
    label_h = 14
    sheet = Image.new("RGB", (len(angles) * size, len(specs) * (size + label_h)), (48, 48, 48))
    draw = ImageDraw.Draw(sheet)
    for r, (method, shading, weighting, v) in enumerate(specs):
        for c, angle in enumerate(angles):
            x, y = c * size, r * (size + label_h)
            tile = Image.fromarray(tiles[(method, shading, weighting, angle, v)])
            if tile.width != size:
                tile = tile.resize((size, size), Image.Resampling.LANCZOS)
            sheet.paste(tile, (x, y + label_h))
            name = "None" if angle is None else f"{angle:g} deg"
            text = name if size < 200 else f"{name} {method} {shading}/{weighting} view{v}"
            draw.text((x + 3, y + 1), text, fill=(255, 255, 150))
    return sheet


# ---------------------------------------------------------------- summary


def summarise(rows: list[dict], angles: list[float | None]) -> list[dict]:
    """Per (method, shading, weighting, angle): CAD design faces (worst spread, meshes whose design
    faces are all flat), tessellation facets still flat; organic RMSE, split and facet%."""
    out = []
    keys = sorted({(r["method"], r["shading"], r["weighting"]) for r in rows})
    for method, shading, weighting in keys:
        for angle in angles:
            a = "None" if angle is None else angle
            sel = [
                r
                for r in rows
                if (r["method"], r["shading"], r["weighting"], r["angle"]) == (method, shading, weighting, a)
            ]
            cad = [r for r in sel if r["kind"] == "cad" and r["design_regions"]]
            org = [r for r in sel if r["kind"] == "organic"]
            worst = max(cad, key=lambda r: r["design_worst"]) if cad else None
            worst_org = max(org, key=lambda r: r["rmse_vs_none"]) if org else None
            out.append(
                {
                    "method": method,
                    "shading": shading,
                    "weighting": weighting,
                    "angle": a,
                    "cad_design_worst": worst["design_worst"] if worst else None,
                    "cad_design_worst_mesh": worst["mesh"] if worst else None,
                    "cad_design_median": float(np.median([r["design_median"] for r in cad])) if cad else None,
                    "cad_meshes_flat": sum(r["design_worst"] <= FLAT_LEVELS for r in cad),
                    "cad_meshes": len(cad),
                    "cad_facets_still_flat": sum(r["facets_still_flat"] for r in sel if r["kind"] == "cad"),
                    "cad_facets": sum(r["facet_regions"] for r in sel if r["kind"] == "cad"),
                    "org_worst_rmse": worst_org["rmse_vs_none"] if worst_org else None,
                    "org_worst_mesh": worst_org["mesh"] if worst_org else None,
                    "org_median_rmse": float(np.median([r["rmse_vs_none"] for r in org])) if org else None,
                    "org_median_split": float(np.median([r["split_fraction"] for r in org])) if org else None,
                    "org_max_split": max(r["split_fraction"] for r in org) if org else None,
                    "org_median_facet_pct": float(np.median([r["facet_pct"] for r in org])) if org else None,
                }
            )
    return out


def print_table(summary: list[dict]) -> None:
    head = (
        f"{'method':6s} {'shading':7s} {'weight':6s} {'angle':>5s} | {'CAD design worst':>16s} {'(mesh)':20s}"
        f" {'flat':>5s} {'facets flat':>11s} | {'org RMSE max':>12s} {'(mesh)':22s} {'median':>6s}"
        f" {'split med':>9s} {'split max':>9s} {'facet% med':>10s}"
    )
    print(head)
    print("-" * len(head))
    for s in summary:
        cad = (
            f"{s['cad_design_worst']:16.0f} {s['cad_design_worst_mesh'] or '':20s}"
            f" {s['cad_meshes_flat']:2d}/{s['cad_meshes']:<2d}"
            f" {s['cad_facets_still_flat']:5d}/{s['cad_facets']:<5d}"
        )
        org = (
            f"{s['org_worst_rmse']:12.2f} {s['org_worst_mesh'] or '':22s} {s['org_median_rmse']:6.2f}"
            f" {s['org_median_split']:9.2f} {s['org_max_split']:9.2f} {s['org_median_facet_pct']:10.1f}"
        )
        print(f"{s['method']:6s} {s['shading']:7s} {s['weighting']:6s} {s['angle']!s:>5s} | {cad} | {org}")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("corpus", type=Path, help="folder with cad/ and organic/ subfolders")
    ap.add_argument("out", type=Path, help="folder for crease.csv and crease.json")
    ap.add_argument("--sheets", type=Path, help="folder for the contact sheets (default OUT/sheets)")
    ap.add_argument("--angles", default=",".join("None" if a is None else str(a) for a in ANGLES))
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--samples", type=int, default=1, help="MSAA samples of the measured renders")
    ap.add_argument("--methods", default="fan,edge", help="fan: Facet's crease; edge: the VTK/Blender rule")
    ap.add_argument("--shadings", default="phong,gouraud")
    ap.add_argument("--weightings", default="angle,mean,area")
    ap.add_argument(
        "--views", default="30:20,210:35", help="azimuth:elevation,...; organic meshes use the first"
    )
    ap.add_argument(
        "--coplanar", type=float, default=1.0, help="degrees: faces within this of a seed are one plane"
    )
    ap.add_argument("--min-pixels", type=int, default=200)
    ap.add_argument("--erode", type=int, default=3, help="pixels removed from each region's border")
    ap.add_argument("--design-angle", type=float, default=35.0, help="neighbour angle of a design face")
    ap.add_argument("--only", default="", help="comma-separated substrings: measure only matching files")
    args = ap.parse_args(argv)
    args.angles = [None if a.strip() == "None" else float(a) for a in args.angles.split(",")]
    if args.angles[0] is not None:
        args.angles.insert(0, None)  # the baseline of the RMSE and facet%
    args.methods = args.methods.split(",")
    args.shadings = args.shadings.split(",")
    args.weightings = args.weightings.split(",")
    args.views = [tuple(float(x) for x in v.split(":")) for v in args.views.split(",")]
    args.sheets = args.sheets or args.out / "sheets"
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    args.sheets.mkdir(parents=True, exist_ok=True)
    only = [s for s in args.only.split(",") if s]
    rows, infos = [], []
    start = time.perf_counter()
    with Renderer() as renderer:
        for kind in ("cad", "organic"):
            for path in sorted((args.corpus / kind).iterdir()):
                if path.suffix.lower() not in FORMATS or (only and not any(s in path.name for s in only)):
                    continue
                t0 = time.perf_counter()
                mesh_rows, info = measure_mesh(renderer, path, kind, args)
                rows += mesh_rows
                infos.append(info)
                print(
                    f"  {kind:7s} {path.name:24s} {info['triangles']:7d} tris"
                    f" {time.perf_counter() - t0:6.1f}s",
                    file=sys.stderr,
                )
        gl = renderer.info().get("renderer", "?")
    summary = summarise(rows, args.angles)
    print_table(summary)
    with open(args.out / "crease.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    meta = {
        "renderer": gl,
        "size": args.size,
        "samples": args.samples,
        "views": args.views,
        "angles": args.angles,
        "coplanar_deg": args.coplanar,
        "min_pixels": args.min_pixels,
        "erode_px": args.erode,
        "design_angle": args.design_angle,
        "seconds": time.perf_counter() - start,
    }
    doc = {"meta": meta, "meshes": infos, "summary": summary, "rows": rows}
    (args.out / "crease.json").write_text(json.dumps(doc, indent=1))
    print(
        f"{len(rows)} rows in {time.perf_counter() - start:.0f}s: {args.out / 'crease.csv'}", file=sys.stderr
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
