"""``facet bench scaling --peers``: a cold thumbnail's time and peak RSS against triangle count,
for Facet and every peer of bench/peers, in one run (issue 21 item 6).

The meshes are tori (a grid of 2m x m quads, 4m² triangles: smooth, closed, no icosphere level),
from 10 k to 4.9 M triangles (under Facet's default limit of 5 M); each runner draws each one
cold as in ``facet bench peers`` (one process, file -> PNG on disk, wall time and peak RSS from
GNU time), the runners in turn for each size. Only the standard library and numpy here (plus
matplotlib for the plot, imported by ``plot`` when it is asked for).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

import _common as common
import numpy as np

POINTS = (10_000, 100_000, 300_000, 1_300_000, 4_900_000)  # asked for; the tori round to 4m²
MAJOR, MINOR = 1.0, 0.35  # radii of the torus


def tube_segments(triangles: int) -> int:
    """m of the torus nearest ``triangles`` (it has 4 m² of them)."""
    return max(3, round(math.sqrt(triangles / 4)))


def torus(triangles: int) -> tuple[np.ndarray, np.ndarray]:
    """A torus of 4 m² triangles, m = ``tube_segments(triangles)``: 2m segments around the axis, m
    around the tube, each quad split in two (vertices (2m * m, 3), faces (4m², 3))."""
    m = tube_segments(triangles)
    n = 2 * m
    u = np.linspace(0.0, 2 * math.pi, n, endpoint=False)[:, None]
    v = np.linspace(0.0, 2 * math.pi, m, endpoint=False)[None, :]
    ring = MAJOR + MINOR * np.cos(v)
    vertices = np.stack([ring * np.cos(u), np.broadcast_to(MINOR * np.sin(v), (n, m)), ring * np.sin(u)],
                        axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n), np.arange(m), indexing="ij")
    a, b = i * m + j, ((i + 1) % n) * m + j
    c, d = ((i + 1) % n) * m + (j + 1) % m, i * m + (j + 1) % m
    faces = np.concatenate([np.stack([a, d, b], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)])
    return vertices, faces


def write_tori(folder: Path, points: list[int]) -> dict[int, str]:
    """Triangle count -> the torus's binary STL."""
    out = {}
    for n in points:
        v, f = torus(n)
        path = folder / f"torus{len(f)}.stl"
        common.write_stl(path, v, f)
        out[len(f)] = str(path)
    return out


def measure(runners: dict[str, Any], tori: dict[int, str], size: int, repeat: int, timeout: float,
            run_process: Callable[..., Any], log: Callable[[str], None]) -> tuple[list[dict], list[str]]:
    """One row per (runner, triangles): median wall s, CPU s and peak RSS MB of ``repeat`` cold runs."""
    rows, notes = [], []
    for triangles, path in tori.items():
        for name, runner in runners.items():
            log(f"scaling: {name} {triangles:,} triangles")
            out = Path(path).with_suffix(f".{name}.png")
            runs = []
            for _ in range(repeat):
                out.unlink(missing_ok=True)
                runs.append(run_process(runner.thumb_cmd(path, size, str(out)), timeout, runner.env))
                if runs[-1].rc != 0 or not out.exists():
                    break
            if runs[-1].rc != 0 or not out.exists():
                notes.append(f"{name} {triangles:,}: {runs[-1].error() if runs[-1].rc else 'no PNG written'}")
                continue
            rows.append({"runner": name, "triangles": triangles, "size": size, "repeat": len(runs),
                         "wall_s": statistics.median(r.wall_s for r in runs),
                         "cpu_s": statistics.median(r.cpu_s for r in runs),
                         "rss_mb": statistics.median(r.rss_mb for r in runs)})
    return rows, notes


def table(rows: list[dict]) -> str:
    """Triangles down, runners across: ``wall s / CPU s / peak RSS MB``; then Facet over each peer
    (CPU, RSS: on a shared machine the wall time follows its load, the CPU time much less)."""
    names = list(dict.fromkeys(r["runner"] for r in rows))
    counts = sorted({r["triangles"] for r in rows})
    at = {(r["runner"], r["triangles"]): r for r in rows}
    peers = [n for n in names if n != "facet"]
    header = ["triangles", *[f"{n} s / CPU / MB" for n in names], *[f"facet/{p} CPU, MB" for p in peers]]
    cells = [header]
    for count in counts:
        line = [f"{count:,}"]
        line += [_cell(at[n, count]) if (n, count) in at else "-" for n in names]
        for p in peers:
            mine, theirs = at.get(("facet", count)), at.get((p, count))
            line.append(f"{mine['cpu_s'] / theirs['cpu_s']:.2f}, {mine['rss_mb'] / theirs['rss_mb']:.2f}"
                        if mine and theirs else "-")
        cells.append(line)
    widths = [max(len(c[i]) for c in cells) for i in range(len(header))]
    out = ["  ".join(c.rjust(w) for c, w in zip(line, widths, strict=True)) for line in cells]
    out.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(out)


def _cell(row: dict) -> str:
    return f"{row['wall_s']:.2f} / {row['cpu_s']:.2f} / {row['rss_mb']:.0f}"


def plot(rows: list[dict], path: Path, title: str) -> None:
    """Three log-log panels, wall time, CPU time and peak RSS against triangles, a line per
    runner (PNG)."""
    import matplotlib  # the bench extra; only the plot needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    panels = (("wall_s", "cold thumbnail, wall s"), ("cpu_s", "cold thumbnail, CPU s (user + sys)"),
              ("rss_mb", "peak RSS, MB"))
    for name in dict.fromkeys(r["runner"] for r in rows):
        mine = sorted((r for r in rows if r["runner"] == name), key=lambda r: r["triangles"])
        for axis, (key, _) in zip(axes, panels, strict=True):
            axis.plot([r["triangles"] for r in mine], [r[key] for r in mine], marker="o", label=name)
    for axis, (_, label) in zip(axes, panels, strict=True):
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel("triangles")
        axis.set_ylabel(label)
        axis.grid(True, which="both", alpha=0.3)
    axes[0].legend()
    fig.suptitle(title, fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
