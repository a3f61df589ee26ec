"""``facet bench scaling``: time per frame as one variable grows, the others fixed, with the
least-squares power law (log time vs log x) over the whole range and over its upper part.

- triangles: UV spheres of about 1e2 ... 1e7 triangles (Phong, 256², 1 directional light);
- pixels: 64² ... 4096² (icosphere4, Phong, 1 light);
- lights: 0 ... 1024 directional lights (icosphere4, Phong, 256²).

Sizes predicted not to fit the time budget (``--budget`` seconds per variable, from the growth of
the measured ones) are skipped with a note; ``--max-triangles`` caps the mesh size.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from app.bench._common import (
    add_common_args,
    describe_machine,
    fit_power,
    format_table,
    frames_for,
    machine_info,
    time_frames,
    write_results,
)
from app.bench.scaling_peers import add_peer_args, run_peers
from app.gpu import GLRenderer
from app.mesh import Mesh, load_builtin, mesh_from_arrays
from app.scene import DirectionalLight, Output, Scene

COLUMNS = [
    ("variable", "variable", "s"),
    ("x", "x", ",d"),
    ("triangles", "tris", ",d"),
    ("pixels", "pixels", ",d"),
    ("lights", "lights", "d"),
    ("ms", "ms", ".2f"),
    ("ms_p90", "p90", ".2f"),
    ("frames", "frames", "d"),
]


def uv_sphere(triangles: int) -> Mesh:
    """A closed UV sphere with about ``triangles`` triangles (rings x segments, poles fanned)."""
    segments = max(3, int(round(math.sqrt(triangles))))
    rings = max(2, int(round(triangles / (2 * segments))) + 1)
    theta = np.linspace(0.0, math.pi, rings + 1)[1:-1]
    phi = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring_vertices = np.c_[(np.sin(t) * np.cos(p)).ravel(), np.cos(t).ravel(), (np.sin(t) * np.sin(p)).ravel()]
    vertices = np.vstack([[0.0, 1.0, 0.0], ring_vertices, [0.0, -1.0, 0.0]])
    ring = lambda i: 1 + i * segments + np.arange(segments)  # noqa: E731
    nxt = lambda a: np.roll(a, -1)  # noqa: E731
    faces = [np.c_[np.zeros(segments, np.int64), nxt(ring(0)), ring(0)]]
    for i in range(rings - 2):
        a, b = ring(i), ring(i + 1)
        faces += [np.c_[a, nxt(a), b], np.c_[nxt(a), nxt(b), b]]
    last = ring(rings - 2)
    faces.append(np.c_[np.full(segments, len(vertices) - 1), last, nxt(last)])
    return mesh_from_arrays(vertices, np.vstack(faces), name=f"uv{triangles}", max_triangles=1 << 28)


def _scene(size: int = 256, lights: int = 1) -> Scene:
    out = Output(width=size, height=size, samples=1)
    if lights == 1:
        return Scene(output=out)
    golden = 2.399963
    dirs = []
    for i in range(lights):
        y = 1.0 - 2.0 * (i + 0.5) / lights
        r = math.sqrt(max(0.0, 1.0 - y * y))
        dirs.append(
            DirectionalLight(
                direction=(r * math.cos(golden * i), y, r * math.sin(golden * i) + 0.5),
                color=(1.0 / lights,) * 3,
            )
        )
    return Scene(output=out, lights=dirs)


def _measure(renderer: GLRenderer, scene: Scene, mesh: Mesh, frames: int) -> tuple[float, Any]:
    """Median seconds per warm Phong frame (and the Timing)."""
    timing = time_frames(lambda: renderer.render(scene, mesh, shading="phong"), frames)
    return timing.median, timing


def _sweep(
    name: str,
    points: list[int],
    x_of,
    prepare,
    renderer: GLRenderer,
    frames: int,
    budget: float,
    notes: list[str],
) -> list[dict]:
    """Measure ``prepare(point) -> (scene, mesh)`` for growing points while the cost of the next
    one, extrapolated linearly in ``x_of(point)`` from the last, fits in ``budget`` seconds."""
    rows: list[dict] = []
    start = time.perf_counter()
    last: tuple[float, float] | None = None  # (x, seconds spent on that point)
    for point in points:
        spent = time.perf_counter() - start
        if last is not None:
            predicted = last[1] * max(1.0, x_of(point) / last[0]) if last[0] > 0 else last[1]
            if spent + predicted > budget:
                notes.append(
                    f"{name}: skipped {x_of(point):,} and above (predicted {predicted:.0f} s, "
                    f"{max(0.0, budget - spent):.0f} s of the {budget:.0f} s budget left)"
                )
                break
        t0 = time.perf_counter()
        scene, mesh = prepare(point)
        median, timing = _measure(renderer, scene, mesh, frames)
        rows.append(
            {
                "variable": name,
                "x": int(x_of(point)) if name != "triangles" else mesh.triangle_count,
                "triangles": mesh.triangle_count,
                "pixels": scene.output.width * scene.output.height,
                "lights": len(scene.lights),
                "ms": median * 1e3,
                "ms_p90": timing.p90 * 1e3,
                "ms_min": timing.fastest * 1e3,
                "frames": timing.frames,
            }
        )
        last = (float(x_of(point)), time.perf_counter() - t0)
    return rows


def fits(rows: list[dict]) -> list[dict]:
    out = []
    for name in ("triangles", "pixels", "lights"):
        sel = [r for r in rows if r["variable"] == name and r["x"] > 0]
        if len(sel) < 2:
            continue
        xs, ys = [r["x"] for r in sel], [r["ms"] for r in sel]
        a_all, _ = fit_power(xs, ys)
        upper = sel[len(sel) // 2 :] if len(sel) >= 4 else sel
        a_up, _ = fit_power([r["x"] for r in upper], [r["ms"] for r in upper])
        out.append(
            {
                "variable": name,
                "exponent": a_all,
                "range": [xs[0], xs[-1]],
                "exponent_upper": a_up,
                "upper_range": [upper[0]["x"], upper[-1]["x"]],
            }
        )
    return out


def run(args: argparse.Namespace) -> int:
    if args.peers:
        return run_peers(args)
    quick = args.quick
    frames = frames_for(args)
    budget = args.budget or (8.0 if quick else 180.0)
    cap = args.max_triangles or (100_000 if quick else 10_000_000)
    tri_points = (
        [int(round(10 ** (k / 2))) for k in range(4, 15)] if not quick else [100, 1000, 10_000, 100_000]
    )
    tri_points = [n for n in tri_points if n <= cap]
    pixel_points = [64, 128, 256, 512, 1024, 2048, 4096] if not quick else [64, 128, 256, 512]
    light_points = [0] + [2**k for k in range(11)] if not quick else [0, 1, 4, 16, 64]
    renderer = GLRenderer(backend=args.backend)
    machine = machine_info(renderer)
    print(f"machine: {describe_machine(machine)}")
    notes: list[str] = []
    if args.max_triangles is None and not quick:
        notes.append(f"triangles capped at {cap:,} (--max-triangles)")
    ico = load_builtin("icosphere4")
    rows = _sweep(
        "triangles",
        tri_points,
        lambda n: n,
        lambda n: (_scene(), uv_sphere(n)),
        renderer,
        frames,
        budget,
        notes,
    )
    rows += _sweep(
        "pixels",
        pixel_points,
        lambda s: s * s,
        lambda s: (_scene(size=s), ico),
        renderer,
        frames,
        budget,
        notes,
    )
    rows += _sweep(
        "lights",
        light_points,
        lambda n: n,
        lambda n: (_scene(lights=n), ico),
        renderer,
        frames,
        budget,
        notes,
    )
    print(format_table(rows, COLUMNS))
    fitted = fits(rows)
    print()
    for f in fitted:
        print(
            f"time ∝ {f['variable']}^{f['exponent']:.2f} over {f['range'][0]:,}-{f['range'][1]:,}; "
            f"^{f['exponent_upper']:.2f} over {f['upper_range'][0]:,}-{f['upper_range'][1]:,}"
        )
    for note in notes:
        print(f"note: {note}")
    settings = {
        "quick": quick,
        "frames": frames,
        "budget_s": budget,
        "max_triangles": cap,
        "mode": "phong",
        "fixed": {"triangles": ico.triangle_count, "size": 256, "lights": 1},
    }
    paths = write_results(Path(args.out), "scaling", machine, settings, rows, fits=fitted, notes=notes)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def register(kinds: Any) -> None:
    parser = kinds.add_parser(
        "scaling",
        help="time per frame vs triangles, pixels and lights, fitted power laws",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_common_args(parser)
    parser.add_argument("--max-triangles", type=int, help="largest mesh (default 1e7; quick 1e5)")
    parser.add_argument("--budget", type=float, help="seconds per variable (default 180; quick 8)")
    add_peer_args(parser)
    parser.set_defaults(func=run)
