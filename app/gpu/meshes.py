"""Mesh buffers on the GPU: the vertex data of a plan uploaded once per (mesh content, vertex data
key) and kept in a byte-bounded LRU; each keeps its vertex arrays per program."""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.common.lru import ByteLRU
from app.mesh import Mesh
from app.plan import Geometry, VariantKey, VertexData


@dataclass
class GpuMesh:
    vbo: Any
    ibo: Any
    vertex_count: int
    nbytes: int
    layout: tuple[tuple[str, int], ...]  # (attribute, floats) in row order
    part_ranges: tuple[tuple[int, int], ...] = ()  # textured: (first, count) per part
    vaos: dict[VariantKey, Any] = field(default_factory=dict)

    def release(self) -> None:
        for vao in self.vaos.values():
            vao.release()
        self.vbo.release()
        if self.ibo is not None:
            self.ibo.release()


class GpuMeshes:
    """Uploaded meshes of one context (``ctx``, a moderngl.Context), bounded by bytes."""

    def __init__(self, ctx: Any, max_bytes: int):
        self.ctx = ctx
        self._cache: ByteLRU[GpuMesh] = ByteLRU(max_bytes, on_evict=GpuMesh.release, keep_oversized=True)

    @property
    def hits(self) -> int:
        return self._cache.hits

    @property
    def misses(self) -> int:
        return self._cache.misses

    def get(self, mesh: Mesh, vertex_data: VertexData) -> GpuMesh:
        key: Hashable = (mesh.content_hash, vertex_data)
        gpu = self._cache.get(key)
        if gpu is None:
            gpu = self._upload(vertex_data.build(mesh))
            self._cache.put(key, gpu, gpu.nbytes)
        return gpu

    def _upload(self, geometry: Geometry) -> GpuMesh:
        vbo = self.ctx.buffer(np.ascontiguousarray(geometry.attributes, dtype=np.float32).tobytes())
        ibo = None
        if geometry.indices is not None:
            ibo = self.ctx.buffer(np.ascontiguousarray(geometry.indices, dtype=np.uint32).tobytes())
            count = geometry.indices.size
        else:
            count = geometry.attributes.shape[0]
        return GpuMesh(vbo, ibo, count, geometry.nbytes, geometry.layout, geometry.part_ranges)

    def vertex_array(self, gpu: GpuMesh, key: VariantKey, program: Any) -> Any:
        vao = gpu.vaos.get(key)
        if vao is None:
            used = [name for name, _ in gpu.layout if name in program]  # the compiler drops unused inputs
            fmt = " ".join(f"{width}f" if name in used else f"{width}x4" for name, width in gpu.layout)
            vao = self.ctx.vertex_array(
                program, [(gpu.vbo, fmt, *used)], index_buffer=gpu.ibo, index_element_size=4
            )
            gpu.vaos[key] = vao
        return vao

    def counts(self) -> tuple[int, int]:
        """(buffers, vertex arrays) held."""
        meshes = self._cache.values()
        return sum(1 + (m.ibo is not None) for m in meshes), sum(len(m.vaos) for m in meshes)

    def __len__(self) -> int:
        return len(self._cache)

    def release(self) -> None:
        self._cache.clear()
