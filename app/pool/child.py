"""Inside a render worker process: one GLRenderer (one GL context) for the process's whole life,
a ByteLRU of parsed meshes, one job at a time. Requests arrive over a Pipe from the pool's slot
thread (app/pool/supervisor.py); a request naming an upload the worker has evicted answers
``NeedMesh`` and gets the bytes again. An unexpected exception answers ``Failed(fault=True)``: the
parent replaces the worker (its GL state is not trusted).

This module imports everything a worker runs, so the fork server preloads it alone
(app/pool/process.py) and a forked worker imports nothing more."""

from __future__ import annotations

import logging
import os
import resource
import signal
from dataclasses import dataclass
from multiprocessing.connection import Connection

import trimesh

from app.common.errors import FacetError
from app.common.lru import ByteLRU
from app.gpu import GLRenderer
from app.gpu.context import internals_report as gl_internals
from app.mesh import Mesh, load_builtin, load_mesh, sandbox
from app.mesh.load import internals_report as mesh_internals
from app.pipeline import draw, pixels_of, render_png, render_sheet
from app.pool.messages import (
    Failed,
    Image,
    MeshInfo,
    MeshRef,
    NeedMesh,
    Outcome,
    Parsed,
    ParseWork,
    Probed,
    ProbeWork,
    RenderWork,
    Reply,
    Request,
    SheetWork,
    Started,
    StartFailed,
)
from app.scene import Output, Scene
from app.settings import MESH_FORMATS
from app.settings.service import Settings

log = logging.getLogger("facet.worker")
WARM_MESH = "teapot"


@dataclass(frozen=True)
class WorkerConfig:
    """What a worker needs of the settings (picklable, sent when it starts)."""

    backend: str | None
    gpu_bytes: int
    mesh_bytes: int
    max_triangles: int
    compress_level: int

    @classmethod
    def from_settings(cls, settings: Settings) -> WorkerConfig:
        return cls(
            settings.gl_backend,
            settings.gpu_mesh_cache_bytes,
            settings.worker_mesh_cache_bytes,
            settings.max_triangles,
            settings.compress_level,
        )


class _NeedMesh(Exception):
    pass


class RenderWorker:
    """Lives in the worker process: one GLRenderer, a parsed-mesh LRU, one job at a time."""

    def __init__(self, config: WorkerConfig):
        self.config = config
        self.renderer = GLRenderer(config.backend, mesh_cache_bytes=config.gpu_bytes)
        self.meshes: ByteLRU[Mesh] = ByteLRU(config.mesh_bytes)
        self.builtins_seen: set[str] = set()
        self.blocked: list[tuple[str, str]] = []  # what the last upload's parser tried (app.mesh.sandbox)
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile the program and allocate the target of the default request (GET /v1/render/teapot);
        run every loader once, so that their lazy imports happen before uploads are parsed under the
        sandbox guard."""
        try:
            render_png(self.renderer, Scene(), load_builtin(WARM_MESH), self.config.compress_level)
            box = trimesh.creation.box()
            for kind in MESH_FORMATS:  # CAD files are read in a child of their own (app/mesh/cad.py)
                data = box.export(file_type=kind, **({"embed_buffers": True} if kind == "gltf" else {}))
                data = data.get("model.gltf", b"") if isinstance(data, dict) else data
                load_mesh(data.encode() if isinstance(data, str) else data, kind)
        except Exception:  # a missing built-in must not stop the worker; the probe reports real trouble
            log.exception("warm-up failed")
        for missing in gl_internals() + mesh_internals():
            log.warning(
                "a library internal Facet relies on is missing (degraded, see SECURITY.md): %s", missing
            )

    def _mesh(
        self, ref: MeshRef, data: bytes | None, siblings: dict[str, bytes] | None
    ) -> tuple[Mesh, bool]:
        if ref.kind == "builtin":
            seen = ref.name in self.builtins_seen
            self.builtins_seen.add(ref.name)
            return load_builtin(ref.name), seen
        mesh = self.meshes.get(ref.hash)
        if mesh is not None:
            return mesh, True
        if data is None:
            raise _NeedMesh
        with sandbox.guard() as guard:  # bytes in: the parser has nothing to open, fetch or run
            try:
                mesh = load_mesh(
                    data,
                    ref.file_type,
                    ref.name,
                    self.config.max_triangles,
                    content_hash=ref.hash,
                    siblings=siblings,
                )
            finally:
                self.blocked = guard.violations
                for event, detail in guard.violations:
                    log.warning("blocked %s while parsing an upload: %s", event, detail)
        self.meshes.put(ref.hash, mesh, mesh.nbytes)
        return mesh, False

    def handle(self, request: Request) -> Reply:
        self.blocked = []
        try:
            mesh, cached = self._mesh(request.mesh, request.data, request.siblings)
        except _NeedMesh:
            return Reply(request.id, NeedMesh())
        except FacetError as exc:
            return self._reply(request, Failed(exc.status, exc.message, exc.field or "mesh"))
        hits = self.renderer.meshes.hits
        try:
            outcome = self._run(request, mesh)
        except FacetError as exc:
            return self._reply(request, Failed(exc.status, exc.message, exc.field))
        except Exception as exc:
            log.exception("render failed")
            # GL state may be broken: the slot replaces this worker
            return self._reply(
                request, Failed(500, f"render failed: {type(exc).__name__}: {exc}", fault=True)
            )
        info = MeshInfo.of(mesh)
        gpu_cached = self.renderer.meshes.hits > hits if not isinstance(request.work, ParseWork) else None
        return self._reply(request, outcome, info, cached, gpu_cached)

    def _reply(
        self,
        request: Request,
        outcome: Outcome,
        mesh: MeshInfo | None = None,
        mesh_cached: bool | None = None,
        gpu_cached: bool | None = None,
    ) -> Reply:
        """Every reply carries what the sandbox blocked and the GL objects the renderer holds."""
        return Reply(
            request.id, outcome, mesh, mesh_cached, gpu_cached, tuple(
                self.blocked
            ), self.renderer.gl_objects()
        )

    def _run(self, request: Request, mesh: Mesh) -> Outcome:
        work, level = request.work, self.config.compress_level
        if isinstance(work, RenderWork):
            result = render_png(self.renderer, work.scene, mesh, level)
        elif isinstance(work, SheetWork):
            result = render_sheet(self.renderer, list(work.scenes), mesh, work.columns, work.gap, level)
        elif isinstance(work, ProbeWork):
            scene = Scene(output=Output(width=work.width, height=work.height, samples=1))
            pixels = pixels_of(draw(self.renderer, scene, mesh))
            return Probed(blank=not int(pixels.max()) > 0)
        else:
            return Parsed()
        return Image(
            result.png, result.width, result.height, result.shading, result.variant, result.precision,
            result.samples, result.reason, result.timings,
        )


def worker_main(conn: Connection, config: WorkerConfig) -> None:
    """The worker process: create the renderer, then answer requests until told to stop (or orphaned)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent decides
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # a crash leaves no core file (it may hold uploads)
    sandbox.install()
    logging.basicConfig(level=logging.INFO, format="facet worker %(process)d: %(levelname)s %(message)s")
    try:
        worker = RenderWorker(config)
    except Exception as exc:
        conn.send(StartFailed(f"{type(exc).__name__}: {exc}"))
        return
    conn.send(Started(os.getpid()))
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            break  # the parent is gone
        if request is None:
            break
        conn.send(worker.handle(request))
    worker.renderer.release()
