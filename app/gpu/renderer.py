"""The GL renderer: draws a ``FramePlan`` (app/plan) and reads the image back.

A GLRenderer owns one headless context for its whole life and keeps warm what is expensive:
compiled programs (by variant key), render targets (by size and samples) and mesh buffers (an LRU
bounded by bytes, keyed by mesh content hash and vertex data). A GL context belongs to the thread
that created it: every method checks that it is called on that thread (``WrongThread``).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any

import moderngl
import numpy as np

from app.gpu.context import GLContext, create_context
from app.gpu.frames import Frame, Frame8
from app.gpu.meshes import GpuMeshes
from app.gpu.programs import ProgramCache
from app.gpu.readback8 import Clamp8Readback
from app.gpu.targets import RenderTargets
from app.gpu.textures import GpuTextures
from app.gpu.uniforms import uniform_values
from app.image.tone import clamp_to_8bit, unpremultiply
from app.mesh import Mesh
from app.plan import FramePlan, Shading, VariantKey, build_plan
from app.scene import Scene
from app.settings import MiB

DEFAULT_MESH_CACHE_BYTES = 512 * MiB
GL_FRAMEBUFFER_SRGB = 0x8DB9


class WrongThread(RuntimeError):
    """A GLRenderer used from a thread other than the one that created its context."""


@dataclass
class _Drawn:
    """A drawn image still on the GPU, not yet resolved."""

    draw: Any  # the framebuffer drawn into: float RGBA premultiplied by coverage
    resolve: Any  # the single-sample framebuffer the float read back resolves into, or None
    plan: FramePlan
    samples: int
    timings: dict[str, float]

    @property
    def texture(self) -> Any:
        """The drawn colour (a multisample texture when samples > 1)."""
        return self.draw.color_attachments[0]


class GLRenderer:
    def __init__(
        self,
        backend: str | None = None,
        mesh_cache_bytes: int = DEFAULT_MESH_CACHE_BYTES,
        egl_device: int | None = None,
    ):
        self.thread = threading.get_ident()
        self.gl: GLContext = create_context(backend, egl_device=egl_device)
        self.ctx = self.gl.ctx
        self.programs = ProgramCache(self.ctx, self.gl.make_current)
        self.meshes = GpuMeshes(self.ctx, mesh_cache_bytes)
        self.textures = GpuTextures(self.ctx)
        self._light_buffer = self.ctx.buffer(reserve=48)
        self._material_buffer = self.ctx.buffer(reserve=48)
        self._readback = bytearray()
        self._clamp8 = Clamp8Readback(self.ctx, self.programs)
        self.targets = RenderTargets(self.ctx, on_release=self._clamp8.release)

    def _check_thread(self) -> None:
        if threading.get_ident() != self.thread:
            raise WrongThread(
                "this renderer's GL context belongs to the thread that created it (a GL context is "
                "current on one thread only): create one renderer per thread"
            )
        self.gl.make_current()

    # -- rendering ----------------------------------------------------------------------------
    def frame(self, plan: FramePlan, mesh: Mesh) -> Frame | Frame8:
        """Draw ``plan`` and read it back as it says: the GPU 8-bit image (``clamp8``) or the float
        image."""
        drawn = self._draw(plan, mesh)
        if plan.readback == "bytes":
            return self._read_bytes(drawn)
        if plan.readback == "clamp8":
            return self._read_8bit(drawn)
        return self._frame(drawn)

    def render(
        self,
        scene: Scene,
        mesh: Mesh,
        shading: Shading | None = None,
        naive_specular: bool = False,
        uber: bool = False,
    ) -> Frame:
        """The float image of ``mesh`` under ``scene`` (its plan built here); ``shading`` forces a
        mode. For tests and benchmarks: the pipeline calls ``frame``."""
        plan = build_plan(scene, mesh, shading=shading, naive_specular=naive_specular, uber=uber,
                          readback="float")
        return self._frame(self._draw(plan, mesh))

    def render_8bit(self, scene: Scene, mesh: Mesh, shading: Shading | None = None) -> Frame8:
        """Like ``render``, tone mapped and quantised on the GPU for ``tone.plain_8bit`` outputs:
        equal to ``clamp_to_8bit`` of the float frame, bit for bit (app/gpu/readback8.py)."""
        plan = build_plan(scene, mesh, shading=shading, readback="clamp8")
        return self._read_8bit(self._draw(plan, mesh))

    def _frame(self, drawn: _Drawn) -> Frame:
        rgb, alpha = self._read_float(drawn)
        plan = drawn.plan
        return Frame(rgb, alpha, plan.shading, plan.variant, drawn.samples, drawn.timings)

    def _read_8bit(self, drawn: _Drawn) -> Frame8:
        t0 = time.perf_counter()
        output = drawn.plan.output
        rgb8 = self._clamp8.read(drawn.texture, drawn.samples, output)
        if rgb8 is None:  # too many pixels for the GPU's list: the host does the whole image
            rgb8 = clamp_to_8bit(*self._read_float(drawn), output)
        drawn.timings["readback"] = time.perf_counter() - t0
        plan = drawn.plan
        return Frame8(rgb8, plan.shading, plan.variant, drawn.samples, drawn.timings)

    def _read_bytes(self, drawn: _Drawn) -> Frame8:
        """An 8-bit target: the driver resolves the samples (a blit), its RGB bytes are the image."""
        t0 = time.perf_counter()
        self.gl.wait()  # the draw finishes here, other threads running meanwhile
        source = drawn.draw if drawn.resolve is None else drawn.resolve
        if drawn.resolve is not None:
            self.ctx.copy_framebuffer(drawn.resolve, drawn.draw)
            self.gl.wait()
        width, height = source.size
        data = source.read(components=3, alignment=1)
        rgb8 = np.frombuffer(data, np.uint8).reshape(height, width, 3)[::-1]
        drawn.timings["readback"] = time.perf_counter() - t0
        plan = drawn.plan
        return Frame8(rgb8, plan.shading, plan.variant, drawn.samples, drawn.timings)

    def _draw(self, plan: FramePlan, mesh: Mesh) -> _Drawn:
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        self._check_thread()
        out = plan.output
        samples = max(1, min(out.samples, self.ctx.max_samples))
        program = self.programs.get(plan.variant)
        t1 = time.perf_counter()
        gpu = self.meshes.get(mesh, plan.vertex_data)
        vao = self.meshes.vertex_array(gpu, plan.variant, program)
        t2 = time.perf_counter()
        self._set_uniforms(program, plan)
        draw, resolve = self.targets.get(out.width, out.height, samples, plan.precision)
        draw.use()
        self.ctx.viewport = (0, 0, out.width, out.height)
        if plan.lighting.table.cull_back:  # glTF doubleSided false on every part
            self.ctx.enable(moderngl.CULL_FACE)
        else:
            self.ctx.disable(moderngl.CULL_FACE)
        self.ctx.enable(moderngl.DEPTH_TEST)
        if plan.precision == "srgb8":  # writes, blends and the clear colour are encoded to sRGB
            self.ctx.enable_direct(GL_FRAMEBUFFER_SRGB)
        else:
            self.ctx.disable_direct(GL_FRAMEBUFFER_SRGB)
        if plan.readback == "bytes":  # the background is the clear colour (linear; composited by coverage)
            draw.clear(*out.background, 0.0, depth=1.0)
        else:
            draw.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        if plan.variant.textured and plan.lighting.surfaces is not None:  # one draw per part
            self.textures.draw(vao, program, gpu.part_ranges, plan.lighting.surfaces)
        else:
            vao.render(moderngl.TRIANGLES, vertices=gpu.vertex_count)
        timings.update(setup=t1 - t0, upload=t2 - t1, draw=time.perf_counter() - t2)
        return _Drawn(draw, resolve, plan, samples, timings)

    def _set_uniforms(self, program: Any, plan: FramePlan) -> None:
        values = uniform_values(plan.lighting, plan.view.mvp, plan.view.view)
        for name, value in values.items():
            if name in program:  # the compiler drops uniforms a variant does not use
                program[name].value = value
        self._light_buffer = self._storage(self._light_buffer, plan.lighting.light_buffer().tobytes(), 0)
        self._light_buffer.bind_to_uniform_block(0)  # the compiled-count variants read a uniform block
        surfaces = plan.lighting.surfaces
        if surfaces is not None:
            self._material_buffer = self._storage(self._material_buffer, surfaces.rows().tobytes(), 7)

    def _storage(self, buffer: Any, data: bytes, binding: int) -> Any:
        """``data`` in ``buffer`` (grown when too small) bound to storage binding ``binding``."""
        data = data or bytes(48)
        if len(data) > buffer.size:
            size = max(len(data), 2 * buffer.size)
            buffer.release()
            buffer = self.ctx.buffer(reserve=size)
        buffer.write(data)
        buffer.bind_to_storage_buffer(binding)
        return buffer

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
        self.gl.wait()  # draw and resolve finish with the GIL released (see GLContext.wait)
        source.read_into(self._readback, components=4, dtype="f4")
        drawn.timings["readback"] = time.perf_counter() - t0
        image = np.frombuffer(self._readback, np.float32, 4 * pixels).reshape(height, width, 4)[::-1]
        return unpremultiply(image)

    # -- diagnostics ----------------------------------------------------------------------------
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
        self._check_thread()
        n = len(points)
        geometric = np.tile([0.0, 0.0, 1.0], (n, 1)) if geometric is None else geometric
        front = np.ones(n, bool) if front is None else front
        rows = np.zeros((n, 3, 4), np.float32)
        rows[:, 0, :3], rows[:, 1, :3], rows[:, 2, :3] = points, normals, geometric
        rows[:, 2, 3] = front
        plan = build_plan(scene, mesh, shading="phong", naive_specular=naive_specular)
        program = self.programs.compute(plan.variant)
        self._set_uniforms(program, plan)
        if "u_count" in program:
            program["u_count"].value = n
        inputs, outputs = self.ctx.buffer(rows.tobytes()), self.ctx.buffer(reserve=max(16, n * 16))
        inputs.bind_to_storage_buffer(1)
        outputs.bind_to_storage_buffer(2)
        program.run(group_x=(n + 63) // 64)
        result = np.frombuffer(outputs.read(), np.float32).reshape(-1, 4)[:n, :3].copy()
        inputs.release()
        outputs.release()
        return result

    def gl_objects(self) -> dict[str, int]:
        """Counts of the GL objects the caches hold (programs, mesh buffers, vertex arrays, targets,
        textures with their samplers)."""
        buffers, vertex_arrays = self.meshes.counts()
        return {
            "programs": len(self.programs.programs),
            "mesh_buffers": buffers,
            "vertex_arrays": vertex_arrays,
            "render_targets": len(self.targets),
            "readback_buffers": self._clamp8.buffer_count(),
            "textures": self.textures.counts(),
        }

    def info(self) -> dict[str, Any]:
        self._check_thread()
        return {**self.gl.info(), "programs": self.programs.stats(), "meshes_cached": len(self.meshes)}

    def release(self) -> None:
        self._check_thread()
        self.meshes.release()
        self.textures.release()
        self.targets.release()
        self.ctx.release()


__all__ = ["Frame", "Frame8", "GLRenderer", "VariantKey", "WrongThread"]
