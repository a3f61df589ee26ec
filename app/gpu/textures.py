"""Textures on the GPU: a part's texels (app/plan/surfaces.py ``PartTexture``) uploaded once per
(content hash, reduction) as an SRGB8_ALPHA8 texture with its mipmaps, in a byte-bounded LRU;
samplers per ``Sampler``; and the textured draw, one range of the mesh per part, each with its
texture (a white texel for a part without one).

Per part, one draw (not a texture array): layers of an array share one size and one sampler,
while parts' textures differ in both (wrap and filters come from the file). The cost is one draw
call per part, which a textured file has few of (CesiumMilkTruck: 4)."""

from __future__ import annotations

from typing import Any

import moderngl
import numpy as np

from app.common.lru import ByteLRU
from app.mesh.texture import Sampler
from app.plan.surfaces import PartTexture, SurfaceTable
from app.settings import MiB

GL_SRGB8_ALPHA8 = 0x8C43
DEFAULT_TEXTURE_CACHE_BYTES = 256 * MiB
_WHITE = np.full((1, 1, 4), 255, np.uint8)


class GpuTextures:
    """The textures and samplers of one context (``ctx``, a moderngl.Context)."""

    def __init__(self, ctx: Any, max_bytes: int = DEFAULT_TEXTURE_CACHE_BYTES):
        self.ctx = ctx
        self._cache: ByteLRU[Any] = ByteLRU(max_bytes, on_evict=lambda t: t.release(), keep_oversized=True)
        self._samplers: dict[Sampler, Any] = {}
        self._white = self._upload(_WHITE)

    def _upload(self, texels: np.ndarray) -> Any:
        height, width = texels.shape[:2]
        texture = self.ctx.texture((width, height), 4, np.ascontiguousarray(texels).tobytes(),
                                   internal_format=GL_SRGB8_ALPHA8)
        texture.build_mipmaps()
        return texture

    def texture(self, part: PartTexture) -> Any:
        texture = self._cache.get(part.key)
        if texture is None:
            texture = self._upload(part.texels)
            self._cache.put(part.key, texture, part.texels.nbytes * 4 // 3)  # with its mipmaps
        return texture

    def sampler(self, sampler: Sampler) -> Any:
        made = self._samplers.get(sampler)
        if made is None:
            made = self.ctx.sampler(
                repeat_x=sampler.wrap_s == "repeat", repeat_y=sampler.wrap_t == "repeat",
                filter=(sampler.min_filter, sampler.mag_filter),
            )
            self._samplers[sampler] = made
        return made

    def draw(self, vao: Any, program: Any, ranges: tuple[tuple[int, int], ...], table: SurfaceTable) -> None:
        """Each part's range of ``vao`` with its texture on unit 0."""
        if "u_texture" in program:
            program["u_texture"].value = 0
        for (first, count), part in zip(ranges, table.textures, strict=True):
            if count == 0:
                continue
            sampler = part.sampler if part is not None else Sampler("clamp", "clamp", moderngl.NEAREST,
                                                                    moderngl.NEAREST)
            (self._white if part is None else self.texture(part)).use(0)
            self.sampler(sampler).use(0)
            if "u_mirror" in program:
                mirror = (float(sampler.wrap_s == "mirror"), float(sampler.wrap_t == "mirror"))
                program["u_mirror"].value = mirror
            if "u_alpha_cutoff" in program:  # -1: the part is drawn whole
                cutoff = part.alpha_cutoff if part is not None and part.alpha_cutoff is not None else -1.0
                program["u_alpha_cutoff"].value = cutoff
                program["u_opacity"].value = part.opacity if part is not None else 1.0
            vao.render(moderngl.TRIANGLES, vertices=count, first=first)

    def counts(self) -> int:
        """Textures and samplers held (the 1×1 white texture not counted)."""
        return len(self._cache) + len(self._samplers)

    def release(self) -> None:
        self._cache.clear()
        for sampler in self._samplers.values():
            sampler.release()
        self._samplers.clear()
        self._white.release()
