"""Measure which default ``normals.crease_angle`` keeps CAD faces flat and organic surfaces smooth
(issue 14, item 1). Renders every mesh of a corpus with the real GL renderer, for each crease angle,
and measures:

- CAD meshes (corpus/cad): the flat-face criterion of the issue's acceptance. Visible planar
  regions (faces grouped by their normal, within --coplanar degrees of a seed face, and by their
  plane offset; one screen-connected patch of >= --min-pixels pixels each) are found from a per-pixel
  face id map (the oracle's scanline rasteriser with the renderer's own view). Each region's pixel
  mask is eroded by --erode pixels, and the spread (max - min, 8-bit levels, worst channel) of the
  pixels inside is taken. Reported: the worst and the median spread over the regions of a mesh.
- Every mesh (organic ones in particular): the RMSE (8-bit levels, over covered pixels) of the
  render against the crease=None render (the lecture's plain average, normals recomputed); the
  fraction of vertices the crease splits; and "facet%": of the pixel pairs straddling a mesh edge
  (adjacent pixels won by two edge-adjacent faces), the share whose intensity jump exceeds the
  crease=None render's jump there by >= 3 levels: hard edges (or facets) made by the crease.

Scene: directional light, infinite viewer, phong and gouraud shading, weighting angle and mean,
normals recomputed (a file's own normals are ignored, as a crease angle does anyway).

Usage: .venv/bin/python scripts/measure_crease.py CORPUS OUT [--sheets DIR] [--angles None,10,...]
Writes OUT/crease.csv (one row per mesh/angle/shading/weighting), OUT/crease.json (rows and the
per-angle summary) and one contact sheet per mesh; prints one summary table.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from app import Renderer, Scene, load_mesh  # noqa: E402
from app.mesh import Mesh  # noqa: E402
from app.oracle.raster import rasterize_chunks, to_window  # noqa: E402
from app.plan import build_plan  # noqa: E402

ANGLES: list[float | None] = [None, 10, 20, 30, 40, 45, 60, 75, 90]
FORMATS = {".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".3mf"}
BASE_LIGHT = np.array([-0.4, 0.6, 0.7])  # the scene default, relative to the default camera (az 30)
FACET_LEVELS = 3.0  # excess jump across a mesh edge that counts as a visible hard edge / facet


# ---------------------------------------------------------------- scenes and renders


def light_for(azimuth: float) -> list[float]:
    """The default light turned with the camera, so each view is lit from the front-left-top."""
    t = math.radians(azimuth - 30.0)
    c, s = math.cos(t), math.sin(t)
    x, y, z = BASE_LIGHT
    return [float(c * x + s * z), float(y), float(-s * x + c * z)]


def make_scene(view: tuple[float, float], size: int, shading: str, weighting: str, angle: float | None) -> Scene:
    azimuth, elevation = view
    return Scene.model_validate(
        {
            "shading": shading,
            "viewer": "infinite",
            "lights": [{"type": "directional", "direction": light_for(azimuth)}],
            "camera": {"azimuth": azimuth, "elevation": elevation},
            "output": {"width": size, "height": size},
            "normals": {"weighting": weighting, "crease_angle": angle, "recompute": True},
        }
    )


def face_id_map(scene: Scene, mesh: Mesh) -> np.ndarray:
    """(H, W) index of the triangle that wins each pixel (-1: background), top row first, from
    the oracle's rasteriser with the renderer's own view (app.plan.build_plan)."""
    plan = build_plan(scene, mesh)
    w, h = plan.output.width, plan.output.height
    win = to_window(plan.view, mesh.vertices)[0][mesh.faces]
    _, _, winner = rasterize_chunks(win, np.zeros((len(mesh.faces), 3, 1)), w, h)
    return winner.reshape(h, w)[::-1]


# ---------------------------------------------------------------- pixel masks (numpy only)


def erode(mask: np.ndarray, pixels: int) -> np.ndarray:
    """Binary erosion with a 3x3 square, ``pixels`` times (Chebyshev distance)."""
    m = mask.copy()
    for _ in range(pixels):
        p = np.pad(m, 1, constant_values=False)
        out = np.ones_like(m)
        for dy in (0, 1, 2):
            for dx in (0, 1, 2):
                out &= p[dy : dy + m.shape[0], dx : dx + m.shape[1]]
        m = out
    return m


def components(mask: np.ndarray) -> list[np.ndarray]:
    """4-connected components of a boolean mask, as boolean masks (min-label propagation)."""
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


# ---------------------------------------------------------------- geometry


def edge_adjacency(mesh: Mesh) -> tuple[np.ndarray, int]:
    """Keys a*F+b (a<b) of face pairs sharing an edge, and the number of edges whose two faces
    traverse them in the same direction (inconsistent winding)."""
    f = mesh.faces
    directed = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], 1).reshape(-1, 2)
    und = np.sort(directed, axis=1)
    fid = np.repeat(np.arange(len(f)), 3)
    order = np.lexsort((und[:, 1], und[:, 0]))
    und, fid, directed = und[order], fid[order], directed[order]
    same = (und[1:] == und[:-1]).all(1)
    a, b = fid[:-1][same], fid[1:][same]
    bad = int(((directed[:-1][same] == directed[1:][same]).all(1)).sum())
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return np.unique(lo * len(f) + hi), bad


def planar_regions(
    mesh: Mesh, ids: np.ndarray, eye: np.ndarray, coplanar_deg: float, min_pixels: int, erode_px: int
) -> list[np.ndarray]:
    """Interior pixel masks of the visible planar regions (see the module docstring)."""
    fn, areas = mesh.face_normals
    centroid = mesh.vertices[mesh.faces].mean(axis=1)
    # canonical orientation: towards the eye (two-sided lighting: a flipped face looks the same)
    flip = np.where(np.einsum("ij,ij->i", fn, eye - centroid) < 0, -1.0, 1.0)
    n = fn * flip[:, None]
    d = np.einsum("ij,ij->i", n, centroid)
    covered = ids >= 0
    counts = np.bincount(ids[covered], minlength=len(fn))
    visible = np.flatnonzero((counts > 0) & (areas > 0))
    visible = visible[np.argsort(-counts[visible], kind="stable")]
    cos_t = math.cos(math.radians(coplanar_deg))
    free = np.ones(len(visible), bool)
    remaining = int(counts[visible].sum())
    regions = []
    for k in range(len(visible)):
        if remaining < min_pixels:
            break
        if not free[k]:
            continue
        seed = visible[k]
        cand = visible[free]
        member = (n[cand] @ n[seed] >= cos_t) & (np.abs(d[cand] - d[seed]) <= 2e-3)
        chosen = cand[member]
        free[np.flatnonzero(free)[member]] = False
        remaining -= int(counts[chosen].sum())
        if counts[chosen].sum() < min_pixels:
            continue
        lookup = np.zeros(len(fn) + 1, bool)
        lookup[chosen] = True
        mask = lookup[ids]  # ids == -1 reads lookup[-1], which is False
        for part in components(mask):
            if part.sum() >= min_pixels:
                inner = erode(part, erode_px)
                if inner.sum() >= 20:
                    regions.append(inner)
    return regions


def edge_pairs(ids: np.ndarray, adjacency: np.ndarray, nfaces: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices (p, q) of adjacent pixels won by two different, edge-adjacent faces."""
    h, w = ids.shape
    flat = ids.ravel()
    idx = np.arange(h * w).reshape(h, w)
    p = np.concatenate([idx[:, :-1].ravel(), idx[:-1, :].ravel()])
    q = np.concatenate([idx[:, 1:].ravel(), idx[1:, :].ravel()])
    a, b = flat[p], flat[q]
    keep = (a >= 0) & (b >= 0) & (a != b)
    p, q, a, b = p[keep], q[keep], a[keep], b[keep]
    keys = np.minimum(a, b) * nfaces + np.maximum(a, b)
    mesh_edge = np.isin(keys, adjacency)
    return p[mesh_edge], q[mesh_edge]


# ---------------------------------------------------------------- one mesh


def split_fraction(mesh: Mesh, weighting: str, angle: float | None) -> float:
    if angle is None:
        return 0.0
    from app.scene import Normals

    vn = mesh.vertex_normals(Normals(weighting=weighting, crease_angle=angle, recompute=True))  # type: ignore[arg-type]
    return len(vn.positions) / len(mesh.vertices) - 1.0


def measure_mesh(renderer: Renderer, path: Path, kind: str, args: argparse.Namespace) -> tuple[list[dict], dict]:
    mesh = load_mesh(path)
    adjacency, bad_winding = edge_adjacency(mesh)
    views = args.views if kind == "cad" else args.views[:1]
    rows, tiles = [], {}
    per_view = []
    for view in views:
        probe = make_scene(view, args.size, "phong", "angle", None)
        ids = face_id_map(probe, mesh)
        eye = build_plan(probe, mesh).view.eye
        regions = planar_regions(mesh, ids, eye, args.coplanar, args.min_pixels, args.erode) if kind == "cad" else []
        pairs = edge_pairs(ids, adjacency, len(mesh.faces))
        per_view.append((view, ids, regions, pairs))
    for shading in args.shadings:
        for weighting in args.weightings:
            base: dict[int, np.ndarray] = {}
            for angle in args.angles:
                t0 = time.perf_counter()
                spreads, sq, npx, facet, nedge = [], 0.0, 0, 0, 0
                for v, (view, ids, regions, (p, q)) in enumerate(per_view):
                    img = renderer.render(mesh, make_scene(view, args.size, shading, weighting, angle)).to_numpy()
                    img = img[..., :3].astype(np.float64)
                    tiles[(shading, weighting, angle, v)] = img.astype(np.uint8)
                    if angle is None:
                        base[v] = img
                    for inner in regions:
                        px = img[inner]
                        spreads.append(float((px.max(axis=0) - px.min(axis=0)).max()))
                    cov = ids >= 0
                    diff = img[cov] - base[v][cov]
                    sq += float((diff**2).sum())
                    npx += diff.size
                    flat_img, flat_base = img.reshape(-1, 3), base[v].reshape(-1, 3)
                    jump = np.abs(flat_img[p] - flat_img[q]).max(axis=1)
                    jump0 = np.abs(flat_base[p] - flat_base[q]).max(axis=1)
                    facet += int((jump - jump0 >= FACET_LEVELS).sum())
                    nedge += len(p)
                rows.append(
                    {
                        "mesh": path.name,
                        "kind": kind,
                        "triangles": mesh.triangle_count,
                        "shading": shading,
                        "weighting": weighting,
                        "angle": "None" if angle is None else angle,
                        "regions": len(spreads),
                        "spread_worst": max(spreads) if spreads else "",
                        "spread_median": float(np.median(spreads)) if spreads else "",
                        "rmse_vs_none": math.sqrt(sq / max(npx, 1)),
                        "split_fraction": split_fraction(mesh, weighting, angle),
                        "facet_pct": 100.0 * facet / max(nedge, 1),
                        "seconds": time.perf_counter() - t0,
                    }
                )
    info = {
        "mesh": path.name,
        "kind": kind,
        "triangles": mesh.triangle_count,
        "vertices": len(mesh.vertices),
        "closed": bool(mesh.closed),
        "file_normals": mesh.normals is not None,
        "degenerate_faces": int((mesh.face_normals[1] == 0).sum()),
        "inconsistent_winding_edges": bad_winding,
        "regions_per_view": [len(r) for _, _, r, _ in per_view],
    }
    write_sheet(tiles, path, kind, args)
    return rows, info


# ---------------------------------------------------------------- contact sheets


def write_sheet(tiles: dict, path: Path, kind: str, args: argparse.Namespace) -> None:
    """Columns: the angles; rows: phong/angle, phong/mean, gouraud/angle (and phong/angle from the
    second view for CAD). Written at full size and as a half-size copy (``*.small.png``)."""
    specs = [("phong", "angle", 0), ("phong", "mean", 0), ("gouraud", "angle", 0)]
    if kind == "cad" and len(args.views) > 1:
        specs.append(("phong", "angle", 1))
    specs = [s for s in specs if (s[0], s[1], args.angles[0], s[2]) in tiles]
    s, label_h = args.size, 16
    sheet = Image.new("RGB", (len(args.angles) * s, len(specs) * (s + label_h)), (40, 40, 40))
    draw = ImageDraw.Draw(sheet)
    for r, (shading, weighting, v) in enumerate(specs):
        for c, angle in enumerate(args.angles):
            x, y = c * s, r * (s + label_h)
            sheet.paste(Image.fromarray(tiles[(shading, weighting, angle, v)]), (x, y + label_h))
            name = "None" if angle is None else f"{angle:g}°"
            draw.text((x + 4, y + 2), f"{name}  {shading}/{weighting} v{v}", fill=(255, 255, 160))
    out = args.sheets / f"{kind}-{path.stem}.png"
    sheet.save(out, optimize=True)
    sheet.resize((sheet.width // 2, sheet.height // 2), Image.LANCZOS).save(out.with_suffix(".small.png"), optimize=True)


# ---------------------------------------------------------------- summary


def summarise(rows: list[dict], angles: list[float | None]) -> list[dict]:
    """Per (angle, shading, weighting): the CAD worst spread over meshes and the median of their
    medians; organic: the worst and median RMSE vs None, the worst split fraction and facet%."""
    out = []
    keys = sorted({(r["shading"], r["weighting"]) for r in rows})
    for shading, weighting in keys:
        for angle in angles:
            a = "None" if angle is None else angle
            sel = [r for r in rows if r["angle"] == a and r["shading"] == shading and r["weighting"] == weighting]
            cad = [r for r in sel if r["kind"] == "cad" and r["regions"]]
            org = [r for r in sel if r["kind"] == "organic"]
            worst_cad = max(cad, key=lambda r: r["spread_worst"]) if cad else None
            worst_org = max(org, key=lambda r: r["rmse_vs_none"]) if org else None
            out.append(
                {
                    "shading": shading,
                    "weighting": weighting,
                    "angle": a,
                    "cad_worst_spread": worst_cad["spread_worst"] if worst_cad else None,
                    "cad_worst_mesh": worst_cad["mesh"] if worst_cad else None,
                    "cad_median_spread": float(np.median([r["spread_median"] for r in cad])) if cad else None,
                    "cad_meshes_flat": sum(r["spread_worst"] <= 2 for r in cad),
                    "cad_meshes": len(cad),
                    "org_worst_rmse": worst_org["rmse_vs_none"] if worst_org else None,
                    "org_worst_mesh": worst_org["mesh"] if worst_org else None,
                    "org_median_rmse": float(np.median([r["rmse_vs_none"] for r in org])) if org else None,
                    "org_max_split": max(r["split_fraction"] for r in org) if org else None,
                    "org_max_facet_pct": max(r["facet_pct"] for r in org) if org else None,
                }
            )
    return out


def print_table(summary: list[dict]) -> None:
    head = (
        f"{'shading':8s} {'weight':6s} {'angle':>5s} | {'CAD worst':>9s} {'(mesh)':22s} {'median':>6s} {'flat':>5s} |"
        f" {'org RMSE max':>12s} {'(mesh)':22s} {'median':>6s} {'split max':>9s} {'facet% max':>10s}"
    )
    print(head)
    print("-" * len(head))
    for s in summary:
        cad = f"{s['cad_worst_spread']:9.0f} {s['cad_worst_mesh'] or '':22s} {s['cad_median_spread']:6.1f} {s['cad_meshes_flat']:2d}/{s['cad_meshes']:<2d}"
        org = f"{s['org_worst_rmse']:12.2f} {s['org_worst_mesh'] or '':22s} {s['org_median_rmse']:6.2f} {s['org_max_split']:9.2f} {s['org_max_facet_pct']:10.1f}"
        print(f"{s['shading']:8s} {s['weighting']:6s} {s['angle']!s:>5s} | {cad} | {org}")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("corpus", type=Path, help="folder with cad/ and organic/ subfolders")
    ap.add_argument("out", type=Path, help="folder for crease.csv and crease.json")
    ap.add_argument("--sheets", type=Path, help="folder for the contact sheets (default OUT/sheets)")
    ap.add_argument("--angles", default=",".join("None" if a is None else str(a) for a in ANGLES))
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--shadings", default="phong,gouraud")
    ap.add_argument("--weightings", default="angle,mean")
    ap.add_argument("--views", default="30:20,210:35", help="azimuth:elevation,...; organic meshes use the first")
    ap.add_argument("--coplanar", type=float, default=1.0, help="degrees: faces within this of a seed are one plane")
    ap.add_argument("--min-pixels", type=int, default=200)
    ap.add_argument("--erode", type=int, default=3, help="pixels removed from each region's border")
    ap.add_argument("--only", default="", help="comma-separated substrings: measure only matching files")
    args = ap.parse_args(argv)
    args.angles = [None if a.strip() == "None" else float(a) for a in args.angles.split(",")]
    if args.angles[0] is not None:
        args.angles.insert(0, None)  # the RMSE and facet% baselines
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
                print(f"  {kind:7s} {path.name:24s} {info['triangles']:7d} tris  {time.perf_counter() - t0:5.1f}s", file=sys.stderr)
        backend = renderer.info().get("renderer", "?")
    summary = summarise(rows, args.angles)
    print_table(summary)
    with open(args.out / "crease.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    meta = {"renderer": backend, "size": args.size, "views": args.views, "angles": args.angles,
            "coplanar_deg": args.coplanar, "min_pixels": args.min_pixels, "erode_px": args.erode,
            "seconds": time.perf_counter() - start}
    (args.out / "crease.json").write_text(json.dumps({"meta": meta, "meshes": infos, "summary": summary, "rows": rows}, indent=1))
    print(f"{len(rows)} rows, {time.perf_counter() - start:.0f}s; {args.out / 'crease.csv'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
