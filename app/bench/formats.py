"""``facet bench formats``: what each image format costs and what it changes, measured in one run
(docs/speed-accuracy.md, "Image formats"). One render per mesh and size (the default scene and the
studio preset: a dark background and a lit, sRGB image), then each encoding of its pixels, timed
interleaved, and its decoded pixels against the PNG's.

Columns: bytes (the file), vs png (its bytes over the PNG's), encode ms (median of interleaved
warm encodes, one thread), fastest (the quickest of them: the least disturbed by other processes
on a shared machine), max and rmse: the error the format adds, in 8-bit levels against
the PNG (which holds the rendered pixels exactly), over every pixel and channel.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np

from app import pipeline
from app.bench._common import (
    add_common_args,
    describe_machine,
    format_table,
    frames_for,
    machine_info,
    time_interleaved,
    write_results,
)
from app.gpu import GLRenderer
from app.image.encode import Encoding, decode_image, encode_image
from app.mesh import load_builtin
from app.scene import Scene
from app.settings import LOSSY_QUALITY

ENCODINGS = {  # label -> how it is written (quality: the documented defaults)
    "png": Encoding("png"),
    "webp lossless": Encoding("webp", lossless=True),
    f"webp q{LOSSY_QUALITY['webp']}": Encoding("webp"),
    f"avif q{LOSSY_QUALITY['avif']}": Encoding("avif"),
    f"jpeg q{LOSSY_QUALITY['jpeg']}": Encoding("jpeg"),
}
SCENES = {"lecture": {}, "studio": {"preset": "studio"}}
COLUMNS = [
    ("scene", "scene", "s"), ("size", "size", "d"), ("format", "format", "s"), ("bytes", "bytes", "d"),
    ("vs_png", "vs png", ".3f"), ("encode_ms", "encode ms", ".2f"), ("fastest_ms", "fastest", ".2f"),
    ("max", "max", ".0f"),
    ("rmse", "rmse", ".3f"),
]


def measure(pixels: np.ndarray, frames: int) -> list[dict[str, Any]]:
    """One row per encoding of ``pixels``: bytes, encode time, error against the exact pixels."""
    encoders = [lambda e=e: encode_image(pixels, e) for e in ENCODINGS.values()]
    timings = time_interleaved(encoders, frames, warmup=1)
    png_bytes = len(timings[0].result)
    rows = []
    for label, timing in zip(ENCODINGS, timings, strict=True):
        data: bytes = timing.result
        error = decode_image(data).astype(np.float64) - pixels.astype(np.float64)
        rows.append({
            "format": label, "bytes": len(data), "vs_png": len(data) / png_bytes, "encode_ms": timing.ms,
            "fastest_ms": timing.fastest * 1e3,
            "max": float(np.abs(error).max()), "rmse": float(np.sqrt(np.mean(error**2))),
        })
    return rows


def run(args: argparse.Namespace) -> int:
    sizes = [256] if args.quick else [256, 1024]
    frames = frames_for(args, default=9, quick=3)
    renderer = GLRenderer(backend=args.backend)
    mesh = load_builtin(args.mesh)
    machine = machine_info(renderer)
    rows = []
    for scene_name, scene_data in SCENES.items():
        for size in sizes:
            scene = Scene.model_validate({**scene_data, "output": {"width": size, "height": size}})
            pixels = pipeline.render_png(renderer, scene, mesh).pixels
            rows += [{"scene": scene_name, "size": size, **row} for row in measure(pixels, frames)]
    renderer.release()
    print(f"machine: {describe_machine(machine)}")
    print(f"facet bench formats: {args.mesh}, {frames} encodes each")
    print(format_table(rows, COLUMNS))
    settings = {"mesh": args.mesh, "sizes": sizes, "frames": frames, "quick": args.quick,
                "encodings": {k: vars(v) for k, v in ENCODINGS.items()}}
    for path in write_results(args.out, "formats", machine, settings, rows):
        print(f"wrote {path}", file=sys.stderr)
    return 0


def register(kinds: Any) -> None:
    parser = kinds.add_parser(
        "formats",
        help="bytes, encode time and error of PNG, WebP, AVIF and JPEG at 256² and 1024²",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_common_args(parser)
    parser.add_argument("--mesh", default="teapot", help="built-in mesh (default %(default)s)")
    parser.set_defaults(func=run)
