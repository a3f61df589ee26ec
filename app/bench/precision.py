"""The framebuffer's precision in ``facet bench accuracy`` (``--parts precision`` for it alone):
the 8-bit image each precision produces (unorm8, float16, float32) against the analytic sphere,
and the time of a warm frame (plan, draw, resolve, read back, tone map; no PNG), at 256² and
1024², MSAA 1 and 4, Phong-shaded icosphere 5 under the default scene. Plus tone ``fit`` against
``normalize``: time, and the brightest pixel each reaches, under three strong lights.

Columns: rmse/max in 8-bit levels over the interior (1 px inside the silhouette), edge: RMSE of
the composited colour in the silhouette band against the supersampled truth (levels); ms: median
of interleaved warm frames; vs f32: the precision's time over float32's in the same run.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from app import pipeline
from app.bench._common import erode, time_interleaved
from app.gpu import GLRenderer
from app.mesh import Mesh, load_builtin
from app.scene import DirectionalLight, Output, Scene

PRECISIONS = ("unorm8", "float16", "float32")
COLUMNS = [
    ("size", "size", "d"), ("msaa", "msaa", "d"), ("precision", "precision", "s"), ("tone", "tone", "s"),
    ("rmse", "rmse", ".3f"), ("max", "max", ".1f"), ("edge_rmse", "edge", ".2f"), ("ms", "ms", ".2f"),
    ("vs_float32", "vs f32", ".2f"), ("brightest", "top", ".0f"),
]


def _pixels_errors(pixels: np.ndarray, truth: Any) -> dict[str, float]:
    """8-bit output against the truth: interior RMSE/max, silhouette band RMSE (composited)."""
    levels = pixels.astype(np.float64)
    inside = erode(truth.coverage >= 0.999)
    diff = levels[inside] - np.clip(truth.rgb[inside], 0.0, 1.0) * 255.0
    edge = levels[truth.band] - truth.composite[truth.band]
    return {
        "rmse": float(np.sqrt(np.mean(diff * diff))),
        "max": float(np.abs(diff).max()),
        "edge_rmse": float(np.sqrt(np.mean(edge * edge))),
        "brightest": float(levels[truth.coverage > 0].max()),
    }


def _scenes(size: int, samples: int, tone: str, lights: list[DirectionalLight] | None) -> dict[str, Scene]:
    base = Scene() if lights is None else Scene(lights=lights)
    out = Output(width=size, height=size, samples=samples, tone=tone)
    return {p: base.model_copy(update={"output": out.model_copy(update={"precision": p})}) for p in PRECISIONS
            if p != "unorm8" or tone in ("clamp", "fit")}


def measure(
    renderer: GLRenderer,
    mesh: Mesh,
    truth_for: Callable[[Scene], Any],
    size: int,
    samples: int,
    frames: int,
    tone: str = "clamp",
    lights: list[DirectionalLight] | None = None,
) -> list[dict[str, Any]]:
    """One row per precision (interleaved timings), errors against ``truth_for``'s sphere."""
    scenes = _scenes(size, samples, tone, lights)
    truth = truth_for(next(iter(scenes.values())).model_copy(
        update={"output": Output(width=size, height=size, samples=1, tone=tone)}))
    fns = [lambda s=s: pipeline.pixels_of(pipeline.draw(renderer, s, mesh)) for s in scenes.values()]
    rows = []
    timings = time_interleaved(fns, frames)
    f32 = timings[list(scenes).index("float32")].ms
    for precision, timing in zip(scenes, timings, strict=True):
        errors = _pixels_errors(timing.result, truth)
        if tone != "clamp":  # the truth is the clamped image: only the brightest pixel compares
            errors = {k: (v if k == "brightest" else float("nan")) for k, v in errors.items()}
        rows.append({"size": size, "msaa": samples, "precision": precision, "tone": tone, "ms": timing.ms,
                     "vs_float32": timing.ms / f32, **errors})
    return rows


STRONG = [DirectionalLight(direction=tuple(d), color=(1.5, 1.2, 1.0)) for d in np.eye(3)]


def run_rows(
    renderer: GLRenderer, truth_for: Callable[[Scene], Any], quick: bool, frames: int
) -> list[dict[str, Any]]:
    mesh = load_builtin("icosphere5")
    rows = []
    for size in [128] if quick else [256, 1024]:
        for samples in (1, 4):
            print(f"... precision {size}x{size} MSAA {samples}", file=sys.stderr, flush=True)
            rows += measure(renderer, mesh, truth_for, size, samples, frames)
        for tone in ("fit", "normalize"):  # the lecture's two ways of keeping I <= 1, under strong lights
            rows += measure(renderer, mesh, truth_for, size, 4, frames, tone, STRONG)
    return rows
