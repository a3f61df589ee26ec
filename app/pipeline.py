"""One render, end to end: validated scene + mesh -> shading choice -> frame -> tone -> PNG.

The CLI, the HTTP workers and the batch tool all call ``render_png``; it is pure apart from the
Renderer (which owns the GL context).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from .auto import choose_shading
from .meshes import Mesh
from .png import DEFAULT_COMPRESS_LEVEL, encode_png
from .renderer import Frame, Renderer
from .scene import Scene
from .tone import clamp_to_8bit, quantize, tone_map


@dataclass
class RenderResult:
    png: bytes
    width: int
    height: int
    shading: str
    variant: str
    samples: int
    reason: str  # why this shading mode (auto explains its choice)
    timings: dict[str, float] = field(default_factory=dict)


def encode_frame(frame: Frame, scene: Scene, compress_level: int = DEFAULT_COMPRESS_LEVEL) -> bytes:
    out = scene.output
    if out.tone == "clamp" and out.bits == 8 and not (out.srgb or out.transparent or any(out.background)):
        return encode_png(clamp_to_8bit(frame.rgb, frame.alpha, out), compress_level)  # the default
    return encode_png(quantize(tone_map(frame.rgb, frame.alpha, out), out.bits), compress_level)


def render_png(
    renderer: Renderer, scene: Scene, mesh: Mesh, compress_level: int = DEFAULT_COMPRESS_LEVEL
) -> RenderResult:
    start = time.perf_counter()
    shading, reason = choose_shading(scene, mesh)
    frame = renderer.render(scene, mesh, shading=shading)
    encode_start = time.perf_counter()
    data = encode_frame(frame, scene, compress_level)
    end = time.perf_counter()
    timings = {**frame.timings, "encode": end - encode_start, "total": end - start}
    return RenderResult(
        data,
        scene.output.width,
        scene.output.height,
        frame.shading,
        frame.variant.label(),
        frame.samples,
        reason,
        timings,
    )
