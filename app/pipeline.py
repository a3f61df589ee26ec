"""One render, end to end: validated scene + mesh -> shading choice -> frame -> tone -> PNG.

The CLI, the HTTP workers and the batch tool all call ``render_png``; it is pure apart from the
Renderer (which owns the GL context).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from app.gpu.renderer import Frame, Frame8, Renderer
from app.image.png import DEFAULT_COMPRESS_LEVEL, encode_png
from app.image.tone import clamp_to_8bit, plain_8bit, quantize, tone_map
from app.mesh.load import Mesh
from app.plan.auto import choose_shading
from app.plan.variants import Shading
from app.scene.contract import Scene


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


def render_frame(renderer: Renderer, scene: Scene, mesh: Mesh, shading: Shading) -> Frame | Frame8:
    """The frame ``encode_frame`` needs: tone mapped on the GPU for the default output."""
    if plain_8bit(scene.output):
        return renderer.render_8bit(scene, mesh, shading=shading)
    return renderer.render(scene, mesh, shading=shading)


def encode_frame(frame: Frame | Frame8, scene: Scene, compress_level: int = DEFAULT_COMPRESS_LEVEL) -> bytes:
    out = scene.output
    if isinstance(frame, Frame8):
        return encode_png(frame.rgb8, compress_level)
    if plain_8bit(out):
        return encode_png(clamp_to_8bit(frame.rgb, frame.alpha, out), compress_level)  # the default
    return encode_png(quantize(tone_map(frame.rgb, frame.alpha, out), out.bits), compress_level)


def render_png(
    renderer: Renderer, scene: Scene, mesh: Mesh, compress_level: int = DEFAULT_COMPRESS_LEVEL
) -> RenderResult:
    start = time.perf_counter()
    shading, reason = choose_shading(scene, mesh)
    frame = render_frame(renderer, scene, mesh, shading)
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
