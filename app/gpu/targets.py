"""The renderer's framebuffers, kept warm by (width, height, samples, precision).

- ``float32`` / ``float16``: a draw framebuffer with an RGBA32F / RGBA16F colour texture
  (multisampled when samples > 1) and depth; with MSAA a single-sample RGBA32F framebuffer that
  the float read backs resolve into (a compute pass, ``resolve.comp``; the 8-bit read back of
  ``clamp8.comp`` reads the samples itself). The colours are textures because compute shaders
  read them.
- ``unorm8`` / ``srgb8``: an RGBA8 (or SRGB8_ALPHA8) colour renderbuffer, multisampled when
  samples > 1, resolved by the driver (a blit) into a single-sample one of the same format whose
  RGB bytes are read back: a quarter of the float target's memory and bandwidth.
"""

from __future__ import annotations

from typing import Any

import moderngl

MAX_TARGETS = 8  # targets kept; all are dropped past this (a service sees few sizes)
FLOAT_DTYPES = {"float32": "f4", "float16": "f2"}
GL_SRGB8_ALPHA8 = 0x8C43
Key = tuple[int, int, int, str]


class RenderTargets:
    def __init__(self, ctx: Any, on_release: Any = None):
        self.ctx = ctx
        self.on_release = on_release  # called when the targets are dropped (per-size buffers)
        self._targets: dict[Key, tuple[Any, Any | None]] = {}

    def __len__(self) -> int:
        return len(self._targets)

    def get(
        self, width: int, height: int, samples: int, precision: str = "float32"
    ) -> tuple[Any, Any | None]:
        """(draw framebuffer, resolve framebuffer or None for one sample)."""
        key = (width, height, samples, precision)
        target = self._targets.get(key)
        if target is None:
            if len(self._targets) >= MAX_TARGETS:
                self.release()
            make = self._float if precision in FLOAT_DTYPES else self._bytes
            target = make(width, height, samples, precision)
            self._targets[key] = target
        return target

    def _float(self, width: int, height: int, samples: int, precision: str) -> tuple[Any, Any | None]:
        dtype = FLOAT_DTYPES[precision]
        resolve = None
        if samples > 1:
            color = self.ctx.texture((width, height), 4, samples=samples, dtype=dtype)
            resolve = self.ctx.framebuffer([self.float_texture(width, height)])
        else:
            color = self.float_texture(width, height, dtype)
        depth = self.ctx.depth_renderbuffer((width, height), samples=samples if samples > 1 else 0)
        return self.ctx.framebuffer([color], depth), resolve

    def _bytes(self, width: int, height: int, samples: int, precision: str) -> tuple[Any, Any | None]:
        def color(count: int) -> Any:
            if precision == "srgb8":  # moderngl's renderbuffers take no internal format: a texture
                return self.ctx.texture((width, height), 4, samples=count, internal_format=GL_SRGB8_ALPHA8)
            return self.ctx.renderbuffer((width, height), 4, samples=count, dtype="f1")

        depth = self.ctx.depth_renderbuffer((width, height), samples=samples if samples > 1 else 0)
        draw = self.ctx.framebuffer([color(samples if samples > 1 else 0)], depth)
        resolve = self.ctx.framebuffer([color(0)]) if samples > 1 else None
        return draw, resolve

    def float_texture(self, width: int, height: int, dtype: str = "f4") -> Any:
        """An RGBA float texture read texel by texel (no filtering)."""
        texture = self.ctx.texture((width, height), 4, dtype=dtype)
        texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return texture

    def release(self) -> None:
        if self.on_release is not None:
            self.on_release()
        for fbos in self._targets.values():
            for fbo in fbos:
                if fbo is None:
                    continue
                for attachment in (*fbo.color_attachments, fbo.depth_attachment):
                    if attachment is not None:
                        attachment.release()
                fbo.release()
        self._targets.clear()
