"""The only code that touches GL objects: upload, draw, resolve, read back.

A Renderer owns one headless context (create it on the thread that uses it) and keeps warm what
is expensive: compiled programs (by variant key), render targets (by size and samples) and mesh
buffers (an LRU bounded by bytes, keyed by mesh content hash and normal options).
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import moderngl
import numpy as np

from app.gpu.context import GLContext, create_context
from app.gpu.frames import Frame, Frame8
from app.gpu.readback8 import Clamp8Readback
from app.gpu.targets import RenderTargets
from app.image.tone import clamp_to_8bit, unpremultiply
from app.mesh.load import Mesh
from app.plan.lighting import Lighting, resolve_lighting
from app.plan.variants import ProgramCache, Shading, VariantKey, variant_for
from app.plan.vertex_data import Geometry, geometry_for
from app.plan.view import make_view
from app.scene.contract import Scene

__all__ = ["Frame", "Frame8", "Renderer"]

DEFAULT_MESH_CACHE_BYTES = 512 * 1024 * 1024


@dataclass
class _Drawn:
    """A drawn image still on the GPU, not yet resolved."""

    draw: Any  # the framebuffer drawn into: float RGBA premultiplied by coverage
    resolve: Any  # the single-sample framebuffer the float read back resolves into, or None
    shading: Shading
    variant: VariantKey
    samples: int
    timings: dict[str, float]

    @property
    def texture(self) -> Any:
        """The drawn colour (a multisample texture when samples > 1)."""
        return self.draw.color_attachments[0]


@dataclass
class _GpuMesh:
    vbo: Any
    ibo: Any
    vertex_count: int
    nbytes: int
    layout: tuple[str, ...]
    vaos: dict[VariantKey, Any] = field(default_factory=dict)

    def release(self) -> None:
        for vao in self.vaos.values():
            vao.release()
        self.vbo.release()
        if self.ibo is not None:
            self.ibo.release()


class Renderer:
    def __init__(self, backend: str | None = None, mesh_cache_bytes: int = DEFAULT_MESH_CACHE_BYTES):
        self.gl: GLContext = create_context(backend)
        self.ctx = self.gl.ctx
        self.programs = ProgramCache(self.ctx, self.gl.make_current)
        self.mesh_cache_bytes = mesh_cache_bytes
        self._meshes: OrderedDict[tuple, _GpuMesh] = OrderedDict()
        self._light_buffer = self.ctx.buffer(reserve=48)
        self._readback = bytearray()
        self._clamp8 = Clamp8Readback(self.ctx, self.programs)
        self.targets = RenderTargets(self.ctx, on_release=self._clamp8.release)
        self.mesh_cache_hits = 0
        self.mesh_cache_misses = 0

    # -- caches -------------------------------------------------------------------------------
    def _gpu_mesh(self, mesh: Mesh, shading: Shading, scene: Scene) -> _GpuMesh:
        key = (mesh.content_hash, "flat") if shading == "flat" else (mesh.content_hash, scene.normals)
        cached = self._meshes.get(key)
        if cached is not None:
            self._meshes.move_to_end(key)
            self.mesh_cache_hits += 1
            return cached
        self.mesh_cache_misses += 1
        geometry = geometry_for(mesh, shading, scene.normals)
        gpu = self._upload(geometry)
        self._meshes[key] = gpu
        total = sum(m.nbytes for m in self._meshes.values())
        while total > self.mesh_cache_bytes and len(self._meshes) > 1:
            _, old = self._meshes.popitem(last=False)
            total -= old.nbytes
            old.release()
        return gpu

    def _upload(self, geometry: Geometry) -> _GpuMesh:
        vbo = self.ctx.buffer(np.ascontiguousarray(geometry.attributes, dtype=np.float32).tobytes())
        ibo = None
        if geometry.indices is not None:
            ibo = self.ctx.buffer(np.ascontiguousarray(geometry.indices, dtype=np.uint32).tobytes())
            count = geometry.indices.size
        else:
            count = geometry.attributes.shape[0]
        return _GpuMesh(vbo, ibo, count, geometry.nbytes, geometry.layout)

    def _vao(self, gpu: _GpuMesh, key: VariantKey, program: Any) -> Any:
        vao = gpu.vaos.get(key)
        if vao is None:
            used = [name for name in gpu.layout if name in program]  # the compiler drops unused inputs
            fmt = " ".join("3f" if name in used else "3x4" for name in gpu.layout)
            vao = self.ctx.vertex_array(
                program, [(gpu.vbo, fmt, *used)], index_buffer=gpu.ibo, index_element_size=4
            )
            gpu.vaos[key] = vao
        return vao

    # -- drawing ------------------------------------------------------------------------------
    def _set_uniforms(self, program: Any, lighting: Lighting, mvp: np.ndarray, view: np.ndarray) -> None:
        values: dict[str, Any] = {
            "u_mvp": tuple(mvp.T.astype(np.float32).ravel()),
            "u_view": tuple(view.T.astype(np.float32).ravel()),
            "u_num_directional": len(lighting.directions),
            "u_num_point": len(lighting.positions),
            "u_ambient_term": tuple(lighting.ambient_term),
            "u_diffuse_color": tuple(lighting.diffuse_color),
            "u_specular_color": tuple(lighting.specular_color),
            "u_m": lighting.m,
            "u_eye": tuple(lighting.eye),
            "u_view_dir": tuple(lighting.view_dir),
            "u_distance_scale": lighting.distance_scale,
            "u_cue_color": tuple(lighting.cue_color) if lighting.cue_color is not None else (0.0, 0.0, 0.0),
            "u_cue_depth": lighting.cue_depth,
            "u_cue_s": lighting.cue_s,
        }
        for name, value in values.items():
            if name in program:  # the compiler drops uniforms a variant does not use
                program[name].value = value

    def _upload_lights(self, lighting: Lighting) -> None:
        data = lighting.light_buffer().tobytes() or bytes(48)
        if len(data) > self._light_buffer.size:
            size = max(len(data), 2 * self._light_buffer.size)
            self._light_buffer.release()
            self._light_buffer = self.ctx.buffer(reserve=size)
        self._light_buffer.write(data)
        self._light_buffer.bind_to_storage_buffer(0)

    def render(
        self,
        scene: Scene,
        mesh: Mesh,
        shading: Shading | None = None,
        naive_specular: bool = False,
        uber: bool = False,
    ) -> Frame:
        """Draw ``mesh`` lit by ``scene``. ``shading`` overrides the scene's mode (needed for auto)."""
        drawn = self._draw(scene, mesh, shading, naive_specular, uber)
        rgb, alpha = self._read_float(drawn)
        return Frame(rgb, alpha, drawn.shading, drawn.variant, drawn.samples, drawn.timings)

    def render_8bit(self, scene: Scene, mesh: Mesh, shading: Shading | None = None) -> Frame8:
        """Like ``render``, tone mapped and quantised on the GPU for ``tone.plain_8bit`` outputs:
        equal to ``clamp_to_8bit`` of the float frame, bit for bit (app/renderer_8bit.py)."""
        drawn = self._draw(scene, mesh, shading, False, False)
        t0 = time.perf_counter()
        rgb8 = self._clamp8.read(drawn.texture, drawn.samples, scene.output)
        if rgb8 is None:  # too many pixels for the GPU's list: the host does the whole image
            rgb8 = clamp_to_8bit(*self._read_float(drawn), scene.output)
        drawn.timings["readback"] = time.perf_counter() - t0
        return Frame8(rgb8, drawn.shading, drawn.variant, drawn.samples, drawn.timings)

    def _draw(
        self, scene: Scene, mesh: Mesh, shading: Shading | None, naive_specular: bool, uber: bool
    ) -> _Drawn:
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        self.gl.make_current()
        mode: Shading = shading or ("phong" if scene.shading == "auto" else scene.shading)  # type: ignore[assignment]
        out = scene.output
        samples = max(1, min(out.samples, self.ctx.max_samples))
        view = make_view(scene.camera, out.width, out.height, mesh.to_normalized)
        lighting = resolve_lighting(scene, view, mesh.center, mesh.radius)
        key = variant_for(scene, mode, mesh.closed, naive_specular)
        if uber:
            key = VariantKey(shading=mode, uber=True)
        program = self.programs.get(key)
        if uber:
            flags = (
                (scene.material.ks > 0)
                | (scene.specular_model == "blinn") << 1
                | (scene.viewer == "local") << 2
            )
            program["u_uber_flags"].value = int(flags)
        t1 = time.perf_counter()
        gpu = self._gpu_mesh(mesh, mode, scene)
        vao = self._vao(gpu, key, program)
        t2 = time.perf_counter()
        self._set_uniforms(program, lighting, view.mvp, view.view)
        self._upload_lights(lighting)
        draw, resolve = self.targets.get(out.width, out.height, samples)
        draw.use()
        self.ctx.viewport = (0, 0, out.width, out.height)
        self.ctx.disable(moderngl.CULL_FACE)
        self.ctx.enable(moderngl.DEPTH_TEST)
        draw.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        vao.render(moderngl.TRIANGLES, vertices=gpu.vertex_count)
        timings.update(setup=t1 - t0, upload=t2 - t1, draw=time.perf_counter() - t2)
        return _Drawn(draw, resolve, mode, key, samples, timings)

    def _read_float(self, drawn: _Drawn) -> tuple[np.ndarray, np.ndarray]:
        """The resolved image as straight RGB and alpha, top row first."""
        t0 = time.perf_counter()
        width, height = drawn.texture.size
        pixels = width * height
        if len(self._readback) < 16 * pixels:  # one host buffer, reused (the frame gets copies)
            self._readback = bytearray(16 * pixels)
        source = drawn.draw
        if drawn.resolve is not None:  # the mean of the samples (resolve.glsl, as the 8-bit path)
            source = drawn.resolve
            program = self.programs.resolve()
            drawn.texture.use(0)
            source.color_attachments[0].bind_to_image(1, read=False, write=True)
            program["u_size"].value = (width, height)
            program["u_samples"].value = drawn.samples
            program.run((width + 7) // 8, (height + 7) // 8)
            self.ctx.memory_barrier()
        source.read_into(self._readback, components=4, dtype="f4")
        drawn.timings["readback"] = time.perf_counter() - t0
        image = np.frombuffer(self._readback, np.float32, 4 * pixels).reshape(height, width, 4)[::-1]
        return unpremultiply(image)

    def evaluate(
        self,
        scene: Scene,
        mesh: Mesh,
        points: np.ndarray,
        normals: np.ndarray,
        geometric: np.ndarray | None = None,
        front: np.ndarray | None = None,
        naive_specular: bool = False,
    ) -> np.ndarray:
        """The shaders' own illumination (``shading_normal`` + ``illuminate``) at exact inputs.

        points, normals (interpolated, not necessarily unit), geometric: (n, 3) in normalised
        space; front: (n,) bools (default all front-facing). Returns (n, 3) float32 intensities,
        before depth cueing. For tests and diagnostics of the GLSL numerics.
        """
        self.gl.make_current()
        n = len(points)
        geometric = np.tile([0.0, 0.0, 1.0], (n, 1)) if geometric is None else geometric
        front = np.ones(n, bool) if front is None else front
        rows = np.zeros((n, 3, 4), np.float32)
        rows[:, 0, :3], rows[:, 1, :3], rows[:, 2, :3] = points, normals, geometric
        rows[:, 2, 3] = front
        out = scene.output
        view = make_view(scene.camera, out.width, out.height, mesh.to_normalized)
        lighting = resolve_lighting(scene, view, mesh.center, mesh.radius)
        program = self.programs.compute(variant_for(scene, "phong", mesh.closed, naive_specular))
        self._set_uniforms(program, lighting, view.mvp, view.view)
        if "u_count" in program:
            program["u_count"].value = n
        self._upload_lights(lighting)
        inputs = self.ctx.buffer(rows.tobytes())
        outputs = self.ctx.buffer(reserve=max(16, n * 16))
        inputs.bind_to_storage_buffer(1)
        outputs.bind_to_storage_buffer(2)
        program.run(group_x=(n + 63) // 64)
        result = np.frombuffer(outputs.read(), np.float32).reshape(-1, 4)[:n, :3].copy()
        inputs.release()
        outputs.release()
        return result

    def gl_objects(self) -> dict[str, int]:
        """Counts of the GL objects held in the caches: programs, uploaded mesh buffers (a vertex and
        maybe an index buffer each), their vertex arrays, render targets (for leak checks)."""
        meshes = list(self._meshes.values())
        return {
            "programs": len(self.programs.programs),
            "mesh_buffers": sum(1 + (m.ibo is not None) for m in meshes),
            "vertex_arrays": sum(len(m.vaos) for m in meshes),
            "render_targets": len(self.targets),
            "readback_buffers": self._clamp8.buffer_count(),
        }

    def info(self) -> dict[str, Any]:
        self.gl.make_current()
        return {**self.gl.info(), "programs": self.programs.stats(), "meshes_cached": len(self._meshes)}

    def release(self) -> None:
        self.gl.make_current()
        for gpu in self._meshes.values():
            gpu.release()
        self._meshes.clear()
        self.targets.release()
        self.ctx.release()
