"""The renderer's 8-bit read back: MSAA resolve, tone "clamp" and quantisation on the GPU
(``clamp8.comp`` with ``resolve.glsl``).

For the default output (``tone.plain_8bit``: tone clamp, 8 bits, black background, no sRGB, no
alpha channel) only the finished bytes need to leave the GPU: 3 bytes a pixel instead of the 16
of the float image, and no host pass over the float image. The result equals
``clamp_to_8bit(*unpremultiply(float image))`` bit for bit (both resolve the samples with the
same ``resolve.glsl``): the GPU takes the float32 path where
it is exact and lists the other pixels (partly covered, next to a rounding tie, NaN or Inf) with
their float values, and the host redoes just those with ``clamp_to_8bit`` itself. Part of the
renderer: the GL objects stay in this module, ``renderer.py`` and ``render_targets.py``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from app.image.tone import clamp_to_8bit, unpremultiply
from app.scene import Output

MIN_UNSURE_CAPACITY = 4096  # pixels listed for the host; past the capacity it redoes the image
GROUP = 64  # clamp8.comp's local size; each invocation does 4 pixels
MAX_GROUPS_X = 32768  # groups per dispatch row (GL guarantees 65535)


def unsure_capacity(width: int, height: int) -> int:
    """Room for an eighth of the pixels (MSAA edges are a few per cent)."""
    return max(MIN_UNSURE_CAPACITY, width * height // 8)


def _packed_bytes(width: int, height: int) -> int:
    """RGB bytes, in whole 12-byte groups of 4 pixels."""
    return 12 * ((width * height + 3) // 4)


class Clamp8Readback:
    """Buffers per image size, the compute program from the renderer's ProgramCache."""

    def __init__(self, ctx: Any, programs: Any):
        self.ctx = ctx
        self.programs = programs
        self._buffers: dict[tuple[int, int], tuple[Any, Any, Any, Any]] = {}
        self.fallbacks = 0  # images redone on the host because too many pixels were unsure
        self.last_unsure = 0  # pixels the host redid in the last image

    def _buffers_for(self, width: int, height: int) -> tuple[Any, Any, Any, Any]:
        buffers = self._buffers.get((width, height))
        if buffers is None:
            capacity = unsure_capacity(width, height)
            buffers = (
                self.ctx.buffer(reserve=_packed_bytes(width, height)),  # RGB bytes, top row first
                self.ctx.buffer(reserve=4),  # unsure count
                self.ctx.buffer(reserve=16 * capacity),  # their premultiplied RGBA
                self.ctx.buffer(reserve=4 * capacity),  # their index (top row first)
            )
            self._buffers[(width, height)] = buffers
        return buffers

    def read(self, texture: Any, samples: int, output: Output) -> np.ndarray | None:
        """(H, W, 3) uint8, top row first; None if the host must redo the whole image.
        ``texture``: the drawn image, a multisample texture of ``samples`` when samples > 1."""
        width, height = texture.size
        packed, count, values, index = self._buffers_for(width, height)
        program = self.programs.clamp8(samples > 1)
        if samples > 1:
            program["u_samples"].value = samples
        count.write(bytes(4))
        texture.use(0)
        packed.bind_to_storage_buffer(3)
        count.bind_to_storage_buffer(4)
        values.bind_to_storage_buffer(5)
        index.bind_to_storage_buffer(6)
        capacity = values.size // 16  # as allocated by _buffers_for
        program["u_size"].value = (width, height)
        program["u_capacity"].value = capacity
        groups = (width * height + 4 * GROUP - 1) // (4 * GROUP)
        program.run(min(groups, MAX_GROUPS_X), (groups + MAX_GROUPS_X - 1) // MAX_GROUPS_X)
        self.ctx.memory_barrier()
        self.last_unsure = unsure = int(np.frombuffer(count.read(), np.uint32)[0])
        if unsure > capacity:
            self.fallbacks += 1
            return None
        data = bytearray(packed.size)  # the frame's own
        packed.read_into(data)
        rgb8 = np.frombuffer(data, np.uint8, 3 * width * height).reshape(height, width, 3)
        if unsure:
            rgba = np.frombuffer(values.read(16 * unsure), np.float32).reshape(unsure, 1, 4)
            at = np.frombuffer(index.read(4 * unsure), np.uint32)
            rgb, alpha = unpremultiply(rgba)
            rgb8.reshape(-1, 3)[at] = clamp_to_8bit(rgb, alpha, output)[:, 0]
        return rgb8

    def buffer_count(self) -> int:
        return 4 * len(self._buffers)

    def release(self) -> None:
        for buffers in self._buffers.values():
            for buffer in buffers:
                buffer.release()
        self._buffers.clear()
