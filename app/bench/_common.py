"""Shared helpers of the benchmarks: timing, error metrics, tables, CSV/JSON, power-law fits.

Timing: ``time_frames`` renders ``warmup`` frames first (program compile, uploads), then takes the
median of ``frames`` warm frames. ``GLRenderer.render`` reads the framebuffer back, which waits for
the GPU to finish, so a frame's time includes the whole draw (and the float read-back).

Error metrics are in 8-bit levels: intensities clamped to [0, 1] and scaled by 255 (the default
``tone: clamp``), all three channels.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.common.files import write_atomic

DEFAULT_OUT = Path("bench/results")
LEVELS = 255.0
DEPTH_JUMP = 0.05


# -- the machine ----------------------------------------------------------------------------


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info(renderer: Any) -> dict[str, Any]:
    """CPU model, cores, GL backend and renderer string: what the numbers were measured on."""
    gl = renderer.gl.info() if hasattr(renderer, "gl") else {}
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "gl_backend": gl.get("backend"),
        "gl_renderer": gl.get("renderer"),
        "gl_version": gl.get("version"),
        "max_samples": gl.get("max_samples"),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "platform": platform.platform(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
    }


def describe_machine(info: dict[str, Any]) -> str:
    return f"{info['cpu']} ({info['cores']} cores), GL: {info['gl_renderer']} via {info['gl_backend']}"


# -- timing ---------------------------------------------------------------------------------


@dataclass
class Timing:
    median: float  # seconds per frame
    p10: float
    p90: float
    frames: int
    result: Any  # what the last call returned (e.g. the Frame)
    gl_median: float = math.nan  # median of the GL part (Frame.timings: setup+upload+draw+readback)
    fastest: float = math.nan  # the quickest frame (least disturbed by other processes)

    @property
    def ms(self) -> float:
        return self.median * 1e3


GL_STAGES = ("setup", "upload", "draw", "readback")


def _summary(samples: list[float], gl: list[float], result: Any) -> Timing:
    ordered = sorted(samples)
    n = len(ordered)
    gl_median = statistics.median(gl) if gl else math.nan
    return Timing(
        statistics.median(ordered),
        ordered[int(0.1 * (n - 1))],
        ordered[int(0.9 * (n - 1))],
        n,
        result,
        gl_median,
        ordered[0],
    )


def time_interleaved(fns: Sequence[Callable[[], Any]], frames: int, warmup: int = 2) -> list[Timing]:
    """Median wall time per call of each of ``fns`` after ``warmup`` untimed rounds. The calls
    alternate (a, b, c, a, b, c, ...), so load from other processes spreads evenly over them."""
    results: list[Any] = [None] * len(fns)
    for _ in range(warmup):
        for i, fn in enumerate(fns):
            results[i] = fn()
    samples: list[list[float]] = [[] for _ in fns]
    gl: list[list[float]] = [[] for _ in fns]
    for _ in range(max(1, frames)):
        for i, fn in enumerate(fns):
            start = time.perf_counter()
            results[i] = fn()
            samples[i].append(time.perf_counter() - start)
            stages = getattr(results[i], "timings", None)
            if isinstance(stages, dict) and all(k in stages for k in GL_STAGES):
                gl[i].append(sum(stages[k] for k in GL_STAGES))
    return [_summary(s, g, r) for s, g, r in zip(samples, gl, results, strict=True)]


def time_frames(fn: Callable[[], Any], frames: int, warmup: int = 2) -> Timing:
    """Median wall time of ``frames`` calls of ``fn`` after ``warmup`` untimed calls."""
    return time_interleaved([fn], frames, warmup)[0]


# -- error metrics --------------------------------------------------------------------------


def to_levels(rgb: np.ndarray) -> np.ndarray:
    return np.clip(np.asarray(rgb, dtype=np.float64), 0.0, 1.0) * LEVELS


def erode(mask: np.ndarray, steps: int = 1) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood lies inside ``mask`` (image borders count as outside)."""
    out = mask.astype(bool)
    for _ in range(steps):
        padded = np.pad(out, 1, constant_values=False)
        acc = np.ones_like(out)
        for dy in (0, 1, 2):
            for dx in (0, 1, 2):
                acc &= padded[dy : dy + out.shape[0], dx : dx + out.shape[1]]
        out = acc
    return out


def depth_edges(depth: np.ndarray, jump: float = DEPTH_JUMP) -> np.ndarray:
    """Pixels next to a jump in eye depth larger than ``jump`` (normalised units: the bounding
    sphere has radius 1): occluding contours inside the silhouette, e.g. a handle over a body."""
    d = np.where(np.isfinite(depth), depth, 1e9)
    edges = np.zeros(d.shape, dtype=bool)
    dy = np.abs(np.diff(d, axis=0)) > jump
    dx = np.abs(np.diff(d, axis=1)) > jump
    edges[1:] |= dy
    edges[:-1] |= dy
    edges[:, 1:] |= dx
    edges[:, :-1] |= dx
    return edges


def interior_mask(
    alpha: np.ndarray, ref_alpha: np.ndarray, ref_depth: np.ndarray | None = None
) -> np.ndarray:
    """Pixels fully covered in both images, one pixel away from any silhouette (and, given the
    reference's depth, from occluding contours inside it). The shading-error region."""
    inside = (alpha >= 0.999) & (ref_alpha >= 0.999)
    if ref_depth is not None:
        inside &= ~depth_edges(ref_depth)
    return erode(inside)


def shading_errors(rgb: np.ndarray, ref_rgb: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """(RMSE, max |error|) in 8-bit levels over ``mask`` (straight colours, all channels)."""
    if not mask.any():
        return math.nan, math.nan
    diff = to_levels(rgb[mask]) - to_levels(ref_rgb[mask])
    return float(np.sqrt(np.mean(diff * diff))), float(np.abs(diff).max())


def peak(
    rgb: np.ndarray, mask: np.ndarray, near: tuple[float, float] | None = None, radius: float = 0.0
) -> tuple[float, float, float]:
    """(brightest level, row, column) over ``mask`` (or within ``radius`` px of ``near``). The
    position is the centroid of the pixels within 0.5 level of the brightest around it (a flat-shaded
    highlight is a whole face): within twice the radius of a disc of their count."""
    if near is not None:
        grid_r, grid_c = np.indices(mask.shape)
        mask = mask & ((grid_r - near[0]) ** 2 + (grid_c - near[1]) ** 2 <= radius * radius)
    if not mask.any():
        return math.nan, math.nan, math.nan
    lum = np.where(mask, to_levels(rgb).mean(axis=2), -1.0)
    r0, c0 = np.unravel_index(int(np.argmax(lum)), lum.shape)
    top = float(lum[r0, c0])
    rows, cols = np.nonzero(lum >= top - 0.5)
    spread = 2.0 * math.sqrt(len(rows) / math.pi) + 1.0
    close = (rows - r0) ** 2 + (cols - c0) ** 2 <= spread * spread
    return top, float(rows[close].mean()), float(cols[close].mean())


# -- output ---------------------------------------------------------------------------------


Column = tuple[str, str, str]  # (row key, header, format spec)


def format_table(rows: Sequence[dict[str, Any]], columns: Sequence[Column]) -> str:
    cells = [[header for _, header, _ in columns]]
    for row in rows:
        line = []
        for key, _, spec in columns:
            value = row.get(key)
            if value is None or (isinstance(value, float) and math.isnan(value)):
                line.append("-")
            else:
                line.append(format(value, spec))
        cells.append(line)
    widths = [max(len(c[i]) for c in cells) for i in range(len(columns))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)) for line in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _plain(value: Any) -> Any:
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_results(
    out_dir: str | os.PathLike[str],
    name: str,
    machine: dict[str, Any],
    settings: dict[str, Any],
    rows: Sequence[dict[str, Any]],
    **extra: Any,
) -> list[Path]:
    """``name.json`` (everything) and ``name.csv`` (the rows) under ``out_dir``, atomically."""
    out = Path(out_dir)
    clean_rows = [{k: _plain(v) for k, v in row.items()} for row in rows]
    document = {"bench": name, "machine": machine, "settings": settings, "rows": clean_rows, **extra}
    text = json.dumps(document, indent=1, default=_plain, allow_nan=False)
    paths = [write_atomic(out / f"{name}.json", text.encode())]
    keys: list[str] = []
    for row in clean_rows:
        keys += [k for k in row if k not in keys]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    writer.writerows(clean_rows)
    paths.append(write_atomic(out / f"{name}.csv", buffer.getvalue().encode()))
    return paths


# -- fits -----------------------------------------------------------------------------------


def fit_power(xs: Sequence[float], ys: Sequence[float]) -> tuple[float, float]:
    """Least squares of log(y) = a log(x) + b over positive pairs: (a, exp(b))."""
    pairs = [(x, y) for x, y in zip(xs, ys, strict=True) if x > 0 and y > 0]
    if len(pairs) < 2:
        return math.nan, math.nan
    lx = np.log([p[0] for p in pairs])
    ly = np.log([p[1] for p in pairs])
    a, b = np.polyfit(lx, ly, 1)
    return float(a), float(math.exp(b))


def pareto_plot(rows: list[dict[str, Any]], path: Path, title: str) -> str:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter
    except ImportError:
        return "matplotlib is not installed (pip install 'facet[bench]'): no plot"
    sizes = sorted({r["size"] for r in rows})
    fig, axes = plt.subplots(1, len(sizes), figsize=(4.2 * len(sizes), 3.6), squeeze=False)
    colors = {"flat": "tab:blue", "gouraud": "tab:orange", "phong": "tab:green"}
    markers = {1: "o", 2: "v", 4: "s", 8: "^"}
    shown = [
        r
        for r in rows
        if r["mesh"].startswith("icosphere") and r["rmse"] > 0 and not r.get("copied_from_msaa")
    ]
    for ax, size in zip(axes[0], sizes, strict=True):
        spheres = [r for r in shown if r["size"] == size]
        for r in spheres:
            ax.scatter(
                r["ms"], r["rmse"], c=colors[r["mode"]], marker=markers.get(r["msaa"], "x"), s=18, alpha=0.8
            )
        front, best = [], math.inf
        for r in sorted(spheres, key=lambda r: r["ms"]):
            if r["rmse"] < best:
                best = r["rmse"]
                front.append(r)
        ax.step([r["ms"] for r in front], [r["rmse"] for r in front], where="post", c="k", lw=0.8)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.set_xlabel("median ms / frame")
        ax.set_ylabel("RMSE (8-bit levels)")
        ax.set_title(f"icospheres 0-6, {size}x{size}", fontsize=9)
        ax.grid(True, which="both", lw=0.3)
    handles = [plt.Line2D([], [], ls="", marker="o", c=c, label=m) for m, c in colors.items()]
    handles += [
        plt.Line2D([], [], ls="", marker=mk, c="grey", label=f"MSAA {s}")
        for s, mk in markers.items()
        if any(r["msaa"] == s for r in shown)
    ]
    axes[0][-1].legend(handles=handles, fontsize=7, loc="upper right")
    fig.suptitle(title, fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=72)
    plt.close(fig)
    return f"plot: {path}"


# -- command line ---------------------------------------------------------------------------


def add_common_args(parser: argparse.ArgumentParser, frames: int = 20) -> None:
    parser.add_argument(
        "--quick", action="store_true", help="a reduced run (under a minute), for smoke tests"
    )
    parser.add_argument(
        "--out", default=str(DEFAULT_OUT), help="folder for the CSV/JSON results (default %(default)s)"
    )
    parser.add_argument(
        "--frames", type=int, default=None, help=f"timed warm frames per point (default {frames})"
    )
    parser.add_argument(
        "--backend", choices=["egl", "osmesa"], help="default: $FACET_GL_BACKEND, else EGL then OSMesa"
    )


def frames_for(args: argparse.Namespace, default: int = 20, quick: int = 5) -> int:
    if args.frames is not None:
        return max(1, int(args.frames))
    return quick if args.quick else default
