"""``facet bench accuracy``: error against time per frame for icospheres 0-6 in each shading mode,
at several sizes and MSAA levels, against the analytic sphere; the teapot against a fine Phong render.

Scene: the default scene (Ka .15, Kd .7, Ks .3, m 11, one directional light, local viewer).
Truth for the spheres: ``analytic_sphere`` at pixel centres, and near the silhouette (2 px either
side) supersampled 8x8 per pixel for the exact disc coverage and the box-filtered colour. Truth for
the teapot: the same 32 Bezier patches tessellated ``--teapot-n`` (default 128: 1.05 M triangles,
like an icosphere of level 8) instead of 10 per patch side, Phong-shaded on the GL renderer at 4x
the size (16 samples per pixel, box-filtered).

Columns: rmse/max over the pixels inside the silhouette (1 px away from it and from occluding
contours); peak: the highlight's brightest level minus the true one and how far it moved (px);
cov: RMSE of alpha against the exact coverage over the silhouette band (%); edge: RMSE of the
colour composited over black in that band (levels); ms: median time per warm frame.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.bench import precision
from app.bench._common import (
    add_common_args,
    describe_machine,
    erode,
    format_table,
    frames_for,
    interior_mask,
    machine_info,
    pareto_plot,
    peak,
    shading_errors,
    time_interleaved,
    to_levels,
    write_results,
)
from app.common import resources
from app.gpu import GLRenderer
from app.mesh import Mesh, load_builtin, mesh_from_arrays
from app.oracle import (
    analytic_sphere,
    depth_cue,
    illuminate,
    intersect_sphere,
    pixel_rays,
    render_reference,
)
from app.plan import make_view, resolve_lighting
from app.scene import Output, Scene

MODES = ("flat", "gouraud", "phong")
SUPERSAMPLE = 8
BAND = 2  # pixels either side of the silhouette
BUDGETS = (0.5, 1.0, 2.0, 4.0, 8.0)

COLUMNS = [
    ("mesh", "mesh", "s"),
    ("triangles", "tris", "d"),
    ("mode", "mode", "s"),
    ("size", "size", "d"),
    ("msaa", "msaa", "d"),
    ("samples", "used", "d"),
    ("ms", "ms", ".2f"),
    ("gl_ms", "gl ms", ".2f"),
    ("rmse", "rmse", ".2f"),
    ("max", "max", ".1f"),
    ("peak_err", "peak", "+.1f"),
    ("peak_shift", "shift", ".1f"),
    ("cov_rmse", "cov%", ".2f"),
    ("edge_rmse", "edge", ".2f"),
]


@dataclass
class Truth:
    rgb: np.ndarray  # (H, W, 3) straight colour at pixel centres (inside: coverage 1)
    coverage: np.ndarray  # (H, W) exact (supersampled) coverage
    composite: np.ndarray  # (H, W, 3) box-filtered colour over black, 8-bit levels
    band: np.ndarray  # (H, W) bool, the silhouette band
    depth: np.ndarray | None  # eye depth, for occluding contours


def _dilate(mask: np.ndarray, steps: int) -> np.ndarray:
    return ~erode(~mask, steps)


def _band(hit: np.ndarray) -> np.ndarray:
    return _dilate(hit, BAND) & ~erode(hit, BAND)


def sphere_truth(scene: Scene, ss: int = SUPERSAMPLE) -> Truth:
    """The analytic unit sphere, supersampled ss x ss in the silhouette band."""
    out = scene.output
    centre = analytic_sphere(scene)
    hit = centre.alpha > 0.5
    band = _band(hit)
    coverage = hit.astype(np.float64)
    composite = to_levels(centre.rgb) * coverage[..., None]
    view = make_view(scene.camera, out.width, out.height)
    lighting = resolve_lighting(scene, view, np.zeros(3), 1.0)
    rows, cols = np.nonzero(band)
    offsets = (np.arange(ss) + 0.5) / ss
    oy, ox = np.meshgrid(offsets, offsets, indexing="ij")
    # window coordinates (y up) of every subsample of every band pixel
    wx = (cols[:, None] + ox.ravel()[None, :]).ravel()
    wy = ((out.height - 1 - rows)[:, None] + (1.0 - oy).ravel()[None, :]).ravel()
    sub_hit, P = intersect_sphere(*pixel_rays(view, wx, wy))
    intensity = illuminate(lighting, P, P)
    eye_depth = -(np.c_[P, np.ones(len(P))] @ view.view.T)[:, 2]
    intensity = depth_cue(lighting, intensity, eye_depth)
    levels = np.zeros((len(sub_hit), 3))
    levels[sub_hit] = to_levels(intensity)
    n = ss * ss
    coverage[rows, cols] = sub_hit.reshape(-1, n).mean(axis=1)
    composite[rows, cols] = levels.reshape(-1, n, 3).mean(axis=1)
    return Truth(centre.rgb, coverage, composite, band, None)


def _box(image: np.ndarray, k: int) -> np.ndarray:
    h, w = image.shape[0] // k, image.shape[1] // k
    return image.reshape(h, k, w, k, *image.shape[2:]).mean(axis=(1, 3))


def fine_teapot(n: int) -> Mesh:
    """The built-in teapot's Bezier patches at n x n quads per patch (meshes/make_builtins.py);
    without that script, the built-in teapot loop-subdivided (trimesh) to a similar count."""
    try:
        vertices, faces = resources.load_script("meshes", "make_builtins.py").teapot(n)
    except (ImportError, OSError):
        import trimesh

        base = load_builtin("teapot")
        vertices, faces = np.asarray(base.vertices), np.asarray(base.faces)
        while len(faces) * 4 <= 2 * n * n * 32 * 1.5:
            vertices, faces = trimesh.remesh.subdivide_loop(vertices, faces, iterations=1)
    return mesh_from_arrays(vertices, faces, name=f"teapot-fine{n}", max_triangles=1 << 26)


def teapot_truth(renderer: GLRenderer, scene: Scene, fine: Mesh, coarse: Mesh, k: int = 4) -> Truth:
    out = scene.output
    big = scene.model_copy(
        update={
            "output": out.model_copy(update={"width": out.width * k, "height": out.height * k, "samples": 1})
        }
    )
    frame = renderer.render(big, fine, shading="phong")
    coverage = _box(frame.alpha.astype(np.float64), k)
    composite = _box(to_levels(frame.rgb) * frame.alpha[..., None], k)
    straight = (
        _box(np.clip(frame.rgb, 0, 1) * frame.alpha[..., None], k) / np.maximum(coverage, 1e-9)[..., None]
    )
    depth = render_reference(
        scene.model_copy(update={"output": out.model_copy(update={"samples": 1})}), coarse, "phong"
    ).depth
    return Truth(straight, coverage, composite, _band(coverage >= 0.5), depth)


def errors(frame: Any, truth: Truth, local_peak: bool) -> dict[str, float]:
    """The error columns of one frame against ``truth``."""
    inside = interior_mask(frame.alpha, truth.coverage, truth.depth)
    rmse, max_err = shading_errors(frame.rgb, truth.rgb, inside)
    true_peak, ty, tx = peak(truth.rgb, inside)
    # several similar highlights (the teapot): look for the frame's near the true one
    radius = 0.1 * frame.alpha.shape[0]
    got_peak, gy, gx = peak(frame.rgb, inside, (ty, tx) if local_peak else None, radius)
    band = truth.band
    cov = frame.alpha[band].astype(np.float64) - truth.coverage[band]
    edge = to_levels(frame.rgb[band]) * frame.alpha[band][:, None] - truth.composite[band]
    return {
        "rmse": rmse,
        "max": max_err,
        "peak_true": true_peak,
        "peak_err": got_peak - true_peak,
        "peak_shift": math.hypot(gy - ty, gx - tx),
        "cov_rmse": 100 * float(np.sqrt(np.mean(cov * cov))),
        "cov_bias": 100 * float(np.mean(cov)),
        "edge_rmse": float(np.sqrt(np.mean(edge * edge))),
    }


def measure(
    renderer: GLRenderer,
    scene: Scene,
    mesh: Mesh,
    truth: Truth,
    frames: int,
) -> list[dict[str, Any]]:
    """One row per shading mode; the modes' frames are timed interleaved."""
    fns = [lambda m=mode: renderer.render(scene, mesh, shading=m) for mode in MODES]
    rows = []
    for mode, timing in zip(MODES, time_interleaved(fns, frames), strict=True):
        frame = timing.result
        rows.append(
            {
                "mesh": mesh.name,
                "triangles": mesh.triangle_count,
                "mode": mode,
                "size": scene.output.width,
                "msaa": scene.output.samples,
                "samples": frame.samples,
                "ms": timing.ms,
                "ms_p90": timing.p90 * 1e3,
                "gl_ms": timing.gl_median * 1e3,
                "frames": timing.frames,
                **errors(frame, truth, local_peak=not mesh.name.startswith("icosphere")),
            }
        )
    return rows


def best_configs(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per size and RMSE budget, the fastest sphere configuration within it."""
    out = []
    for size in sorted({r["size"] for r in rows}):
        spheres = [r for r in rows if r["size"] == size and r["mesh"].startswith("icosphere")]
        for budget in BUDGETS:
            fits = [r for r in spheres if r["rmse"] <= budget]
            if fits:
                r = min(fits, key=lambda r: r["ms"])
                out.append(
                    {
                        "size": size,
                        "budget": budget,
                        "mesh": r["mesh"],
                        "mode": r["mode"],
                        "msaa": r["msaa"],
                        "ms": r["ms"],
                        "rmse": r["rmse"],
                    }
                )
    return out


def run(args: argparse.Namespace) -> int:
    if args.parts == "precision":
        return run_precision(args)
    quick = args.quick
    levels = [0, 2, 4] if quick else list(range(7))
    sizes = [128] if quick else [256, 1024]
    msaa = [1, 4] if quick else [1, 4, 8]
    teapot_n = args.teapot_n or (24 if quick else 128)
    frames = frames_for(args)
    renderer = GLRenderer(backend=args.backend)
    machine = machine_info(renderer)
    max_samples = int(machine.get("max_samples") or 1)
    print(f"machine: {describe_machine(machine)}")
    rows = []
    teapot = load_builtin("teapot")
    fine = fine_teapot(teapot_n)
    for size in sizes:
        base = Scene(output=Output(width=size, height=size, samples=1))
        truth = sphere_truth(base)
        tea_truth = teapot_truth(renderer, base, fine, teapot)
        measured: dict[int, list[dict[str, Any]]] = {}  # by the sample count the context uses
        for samples in msaa:
            used = max(1, min(samples, max_samples))
            if used in measured:  # clamped to a level already measured: the same frames
                rows += [{**row, "msaa": samples, "copied_from_msaa": row["msaa"]} for row in measured[used]]
                continue
            print(f"... {size}x{size} MSAA {samples}", file=sys.stderr, flush=True)
            scene = base.model_copy(update={"output": base.output.model_copy(update={"samples": samples})})
            group: list[dict[str, Any]] = []
            for level in levels:
                group += measure(renderer, scene, load_builtin(f"icosphere{level}"), truth, frames)
            group += measure(renderer, scene, teapot, tea_truth, frames)
            measured[used] = group
            rows += group
    print(format_table(rows, COLUMNS))
    best = best_configs(rows)
    print("\nfastest sphere configuration within an RMSE budget:")
    print(
        format_table(
            best,
            [
                ("size", "size", "d"),
                ("budget", "budget", "g"),
                ("mesh", "mesh", "s"),
                ("mode", "mode", "s"),
                ("msaa", "msaa", "d"),
                ("ms", "ms", ".2f"),
                ("rmse", "rmse", ".2f"),
            ],
        )
    )
    pairs = sorted({(r["msaa"], r["samples"]) for r in rows})
    notes = [
        f"MSAA {a} runs with {b} samples here (GL_MAX_SAMPLES {max_samples}): rows copied from MSAA {b}"
        for a, b in pairs
        if a != b
    ]
    notes.append(f"teapot reference: {fine.name}, {fine.triangle_count} triangles, Phong, 4x4 supersampled")
    for note in notes:
        print(f"note: {note}")
    settings = {
        "quick": quick,
        "frames": frames,
        "levels": levels,
        "sizes": sizes,
        "msaa": msaa,
        "teapot_n": teapot_n,
        "scene": Scene().model_dump(mode="json", exclude={"output"}),
        "supersample": SUPERSAMPLE,
        "band_px": BAND,
    }
    out = Path(args.out)
    paths = write_results(
        out,
        "accuracy",
        machine,
        settings,
        rows,
        best=best,
        notes=notes,
        units={"ms": "median ms per warm frame", "rmse": "8-bit levels", "cov_rmse": "% coverage"},
    )
    if not args.no_plot:
        print(
            pareto_plot(
                rows, Path(args.plot) if args.plot else out / "accuracy_pareto.png", describe_machine(machine)
            )
        )
    print("wrote " + ", ".join(str(p) for p in paths))
    return run_precision(args) if args.parts == "all" else 0


def run_precision(args: argparse.Namespace) -> int:
    """The precision axis (app/bench/precision.py): its own table and results file."""
    renderer = GLRenderer(backend=args.backend)
    machine = machine_info(renderer)
    print(f"\nframebuffer precision, machine: {describe_machine(machine)}")
    rows = precision.run_rows(renderer, sphere_truth, args.quick, frames_for(args))
    print(format_table(rows, precision.COLUMNS))
    paths = write_results(Path(args.out), "accuracy-precision", machine, {"quick": args.quick}, rows,
                          units={"ms": "median ms per warm frame (no PNG)", "rmse": "8-bit levels"})
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def register(kinds: Any) -> None:
    parser = kinds.add_parser(
        "accuracy",
        help="error vs time: shading modes, tessellation, MSAA (vs the analytic sphere)",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_common_args(parser)
    parser.add_argument(
        "--teapot-n", type=int, help="tessellation of the teapot reference (default 128; quick 24)"
    )
    parser.add_argument("--parts", choices=["all", "modes", "precision"], default="all",
                        help="modes: shading x tessellation x MSAA; precision: the framebuffer (default all)")
    parser.add_argument("--plot", help="Pareto plot PNG path (default OUT/accuracy_pareto.png)")
    parser.add_argument("--no-plot", action="store_true")
    parser.set_defaults(func=run)
