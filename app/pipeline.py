"""The one place a render is assembled: scene + mesh -> ``FramePlan`` -> GPU frame -> tone map and
quantisation -> an image file (PNG, WebP, AVIF or JPEG: ``scene.output.format``, PNG when
unset). The CLI, the HTTP workers (single images and contact sheets), the batch
workers and the Python API all call it.

The stages are separate so that the batch can run them on different threads: ``draw`` (plan and
GPU, on the renderer's thread), then ``finish`` (pixels and PNG, on any thread).
"""

from __future__ import annotations

import io
import os
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.common.files import write_atomic
from app.gpu import Frame, Frame8, GLRenderer
from app.image.encode import Encoding, encode_image
from app.image.png import encode_png
from app.image.sheet import compose_sheet
from app.image.tone import clamp_to_8bit, quantize, tone_map
from app.mesh import Mesh
from app.plan import FramePlan, build_plan
from app.scene import Scene
from app.settings import DEFAULT_COMPRESS_LEVEL


@dataclass
class RenderResult:
    """A finished image: the file's bytes (``data``, in ``format``), its pixels and how it was made."""

    data: bytes  # the image file: PNG, WebP, AVIF or JPEG (``format``)
    pixels: np.ndarray  # (H, W, 3|4) uint8 or uint16, top row first (what was encoded)
    shading: str  # the mode drawn (auto's choice)
    reason: str  # why this mode ("requested", or auto's explanation)
    variant: str  # the shader variant's label
    precision: str  # the framebuffer's precision
    samples: int  # MSAA samples used
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage
    format: str = "png"  # png, webp, avif or jpeg

    @property
    def media_type(self) -> str:
        """``image/png``, ``image/webp``, ``image/avif`` or ``image/jpeg``."""
        return Encoding(self.format).media_type

    @property
    def png(self) -> bytes:
        """The image as PNG bytes: ``data`` itself for a PNG, else the pixels encoded now."""
        return self.data if self.format == "png" else encode_png(self.pixels)

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])

    def to_numpy(self) -> np.ndarray:
        """A copy of the pixels: (H, W, 3) or (H, W, 4) with alpha; uint8, or uint16 for 16-bit."""
        return self.pixels.copy()

    def to_pil(self) -> Any:
        """The image as a PIL.Image, decoded from ``data`` by Pillow (16-bit PNGs included)."""
        from PIL import Image  # Pillow only for this conversion

        return Image.open(io.BytesIO(self.data))

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the image file (``data``, in ``format``) atomically (never a partial file);
        returns the path."""
        return write_atomic(path, self.data)

    def _repr_png_(self) -> bytes:
        """Jupyter and IPython show the image."""
        return self.png


@dataclass
class Drawn:
    """A frame drawn for a plan, not yet turned into pixels."""

    plan: FramePlan
    frame: Frame | Frame8
    seconds: float  # planning and drawing


class _RecentPlans(threading.local):
    """The plans of the last few (scene, mesh) pairs drawn on this thread, by identity: a Scene is
    frozen and a Mesh's arrays are read-only, so the same two objects always give the same plan
    (a warm loop over one scene and mesh plans once; about 0.4 ms a frame)."""

    size = 8

    def __init__(self) -> None:
        self.recent: list[tuple[Mesh, FramePlan]] = []  # newest first

    def plan(self, scene: Scene, mesh: Mesh) -> FramePlan:
        for seen, plan in self.recent:
            if plan.scene is scene and seen is mesh:
                return plan
        plan = build_plan(scene, mesh)
        self.recent = [(mesh, plan), *self.recent[: self.size - 1]]
        return plan


_recent = _RecentPlans()


def draw(renderer: GLRenderer, scene: Scene, mesh: Mesh) -> Drawn:
    """Plan and draw (on the renderer's thread)."""
    start = time.perf_counter()
    plan = _recent.plan(scene, mesh)
    frame = renderer.frame(plan, mesh)
    return Drawn(plan, frame, time.perf_counter() - start)


def pixels_of(drawn: Drawn) -> np.ndarray:
    """The output pixels of a drawn frame: tone mapped and quantised as the scene's output says."""
    frame, out = drawn.frame, drawn.plan.output
    if isinstance(frame, Frame8):
        return frame.rgb8
    if drawn.plan.readback == "clamp8":  # the plain 8-bit output, read back as floats
        return clamp_to_8bit(frame.rgb, frame.alpha, out)
    return quantize(tone_map(frame.rgb, frame.alpha, out), out.bits)


def finish(drawn: Drawn, compress_level: int = DEFAULT_COMPRESS_LEVEL) -> RenderResult:
    """Pixels and the image file of a drawn frame (any thread)."""
    start = time.perf_counter()
    pixels = pixels_of(drawn)
    encode_start = time.perf_counter()
    encoding = Encoding.of(drawn.plan.output, compress_level)
    data = encode_image(pixels, encoding)
    end = time.perf_counter()
    frame = drawn.frame
    timings = {
        **frame.timings,
        "plan": drawn.seconds - sum(frame.timings.values()),
        "tone": encode_start - start,
        "encode": end - encode_start,
        "total": drawn.seconds + (end - start),
    }
    plan = drawn.plan
    return RenderResult(
        data, pixels, plan.shading, plan.reason, plan.label, plan.precision, frame.samples, timings,
        encoding.format,
    )


def render_png(
    renderer: GLRenderer, scene: Scene, mesh: Mesh, compress_level: int = DEFAULT_COMPRESS_LEVEL
) -> RenderResult:
    """One image of ``mesh`` under ``scene``."""
    return finish(draw(renderer, scene, mesh), compress_level)


def render_sheet(
    renderer: GLRenderer,
    scenes: list[Scene],
    mesh: Mesh,
    columns: int,
    gap: int,
    compress_level: int = DEFAULT_COMPRESS_LEVEL,
) -> RenderResult:
    """A contact sheet: one tile per scene (all with the same output settings), ``columns`` wide,
    ``gap`` pixels of background between tiles. Each tile takes the same path as a single image."""
    start = time.perf_counter()
    tiles, shadings, precisions = [], [], []
    for scene in scenes:
        drawn = draw(renderer, scene, mesh)
        tiles.append(pixels_of(drawn))
        shadings.append(drawn.plan.shading)
        precisions.append(drawn.plan.precision)
    sheet = compose_sheet(tiles, columns, gap, scenes[0].output)
    encode_start = time.perf_counter()
    encoding = Encoding.of(scenes[0].output, compress_level)
    data = encode_image(sheet, encoding)
    end = time.perf_counter()
    shading = shadings[0] if len(set(shadings)) == 1 else "mixed"
    precision = precisions[0] if len(set(precisions)) == 1 else "mixed"
    timings = {"encode": end - encode_start, "total": end - start}
    samples = scenes[0].output.samples
    return RenderResult(
        data, sheet, shading, "sheet", f"{len(tiles)} tiles", precision, samples, timings, encoding.format
    )
