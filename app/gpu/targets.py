"""The renderer's framebuffers, kept warm by (width, height, samples). Part of the renderer: the
GL objects stay in this module, ``renderer.py`` and ``renderer_8bit.py``.

A target is a draw framebuffer (float RGBA32F colour texture, multisampled when samples > 1, and
depth) and, with MSAA, a single-sample framebuffer that the float read back resolves into (a
compute pass, ``resolve.comp``). The colours are textures because compute shaders read them.
"""

from __future__ import annotations

from typing import Any

import moderngl

MAX_TARGETS = 8  # targets kept; all are dropped past this (a service sees few sizes)


class RenderTargets:
    def __init__(self, ctx: Any, on_release: Any = None):
        self.ctx = ctx
        self.on_release = on_release  # called when the targets are dropped (per-size buffers)
        self._targets: dict[tuple[int, int, int], tuple[Any, Any | None]] = {}

    def __len__(self) -> int:
        return len(self._targets)

    def get(self, width: int, height: int, samples: int) -> tuple[Any, Any | None]:
        """(draw framebuffer, resolve framebuffer or None for one sample)."""
        key = (width, height, samples)
        target = self._targets.get(key)
        if target is None:
            if len(self._targets) >= MAX_TARGETS:
                self.release()
            resolve = None
            if samples > 1:
                color = self.ctx.texture((width, height), 4, samples=samples, dtype="f4")
                resolve = self.ctx.framebuffer([self.float_texture(width, height)])
            else:
                color = self.float_texture(width, height)
            depth = self.ctx.depth_renderbuffer((width, height), samples=samples if samples > 1 else 0)
            target = (self.ctx.framebuffer([color], depth), resolve)
            self._targets[key] = target
        return target

    def float_texture(self, width: int, height: int) -> Any:
        """An RGBA32F texture read texel by texel (no filtering)."""
        texture = self.ctx.texture((width, height), 4, dtype="f4")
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
