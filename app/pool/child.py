"""Inside a render worker process: one Renderer (one GL context) for the process's whole life, a
ByteLRU of parsed meshes, one job at a time. Jobs arrive over a Pipe from the pool's slot thread
(app/slot.py); a job naming an upload the worker has evicted answers ``need_mesh`` and gets the
bytes again. An unexpected exception answers ``fault``: the parent replaces the worker (its GL
state is not trusted)."""

from __future__ import annotations

import logging
import os
import resource
import signal
import time
from multiprocessing.connection import Connection
from typing import Any

from app.common.lru import ByteLRU
from app.mesh import sandbox
from app.pool.messages import MeshRef

log = logging.getLogger("facet.worker")
WARM_MESH = "teapot"
WARM_FORMATS = ("stl", "obj", "ply", "off", "glb", "gltf")


class _NeedMesh(Exception):
    pass


def _reply_error(status: int, message: str, field: str | None = None) -> dict[str, Any]:
    return {"ok": False, "status": status, "message": message, "field": field}


class _Worker:
    """Lives in the worker process: one Renderer, a parsed-mesh LRU, one job at a time."""

    def __init__(self, config: dict[str, Any]):
        from app.gpu.renderer import Renderer

        self.config = config
        self.renderer = Renderer(config["backend"], mesh_cache_bytes=config["gpu_bytes"])
        self.meshes: ByteLRU[Any] = ByteLRU(config["mesh_bytes"])
        self.builtins_seen: set[str] = set()
        self.blocked: list[tuple[str, str]] = []  # what the last upload's parser tried (app.sandbox)
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile the program and allocate the target of the default request (GET /v1/render/teapot);
        run every loader once, so that their lazy imports happen before uploads are parsed under the
        sandbox guard."""
        import trimesh

        from app.mesh.load import load_builtin, load_mesh
        from app.pipeline import render_png
        from app.scene.contract import Scene

        try:
            render_png(self.renderer, Scene(), load_builtin(WARM_MESH), self.config["compress_level"])
            box = trimesh.creation.box()
            for kind in WARM_FORMATS:
                data = box.export(file_type=kind, **({"embed_buffers": True} if kind == "gltf" else {}))
                data = data.get("model.gltf", b"") if isinstance(data, dict) else data
                load_mesh(data.encode() if isinstance(data, str) else data, kind)
        except Exception:  # a missing built-in must not stop the worker; the probe reports real trouble
            log.exception("warm-up failed")

    def _mesh(self, ref: MeshRef, data: bytes | None) -> tuple[Any, bool]:
        from app.mesh.load import load_builtin, load_mesh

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
                    data, file_type=ref.file_type, name=ref.name, max_triangles=self.config["max_triangles"]
                )
            finally:
                self.blocked = guard.violations
                for event, detail in guard.violations:
                    log.warning("blocked %s while parsing an upload: %s", event, detail)
        size = sum(a.nbytes for a in (mesh.vertices, mesh.faces, mesh.normals) if a is not None)
        self.meshes.put(ref.hash, mesh, size)
        return mesh, False

    def handle(self, message: dict[str, Any]) -> dict[str, Any]:
        from app.mesh.load import MeshError

        kind = message["kind"]
        self.blocked = []
        try:
            mesh, cached = self._mesh(message["mesh"], message.get("data"))
        except _NeedMesh:
            return {"id": message["id"], "need_mesh": True}
        except MeshError as exc:
            return self._answer(message, _reply_error(exc.status, exc.message, "mesh"))
        hits = self.renderer.mesh_cache_hits
        try:
            reply = getattr(self, f"_do_{kind}")(message, mesh)
        except MeshError as exc:
            return self._answer(message, _reply_error(exc.status, exc.message, "mesh"))
        except Exception as exc:
            log.exception("render failed")
            error = _reply_error(500, f"render failed: {type(exc).__name__}: {exc}")
            return self._answer(message, {**error, "fault": True})  # GL state may be broken: replace me
        info = {
            "hash": mesh.content_hash,
            "name": mesh.name,
            "triangles": mesh.triangle_count,
            "vertices": int(len(mesh.vertices)),
            "closed": mesh.closed,
        }
        gpu_cached = self.renderer.mesh_cache_hits > hits if kind != "parse" else None
        return self._answer(
            message, {"ok": True, "mesh_cached": cached, "gpu_cached": gpu_cached, "mesh": info, **reply}
        )

    def _answer(self, message: dict[str, Any], reply: dict[str, Any]) -> dict[str, Any]:
        """Every answer carries what the sandbox blocked and the GL objects the renderer holds."""
        return {"id": message["id"], **reply, "blocked": self.blocked, "gl": self.renderer.gl_objects()}

    def _do_parse(self, message: dict[str, Any], mesh: Any) -> dict[str, Any]:
        return {}

    def _do_render(self, message: dict[str, Any], mesh: Any) -> dict[str, Any]:
        from app.pipeline import render_png

        result = render_png(self.renderer, message["scene"], mesh, self.config["compress_level"])
        return {
            "png": result.png,
            "width": result.width,
            "height": result.height,
            "shading": result.shading,
            "variant": result.variant,
            "samples": result.samples,
            "reason": result.reason,
            "timings": result.timings,
        }

    def _do_probe(self, message: dict[str, Any], mesh: Any) -> dict[str, Any]:
        from app.scene.contract import Output, Scene

        scene = Scene(output=Output(width=message["width"], height=message["height"], samples=1))
        frame = self.renderer.render(scene, mesh)
        return {"blank": not (float(frame.alpha.max()) > 0.0 and float(frame.rgb.max()) > 0.0)}

    def _do_sheet(self, message: dict[str, Any], mesh: Any) -> dict[str, Any]:
        import numpy as np

        from app.image.png import encode_png
        from app.image.tone import quantize, tone_map
        from app.plan.auto import choose_shading

        start = time.perf_counter()
        scenes = message["scenes"]
        columns, gap = message["columns"], message["gap"]
        tiles, shadings = [], []
        for scene in scenes:
            mode, _ = choose_shading(scene, mesh)
            frame = self.renderer.render(scene, mesh, shading=mode)
            tiles.append(quantize(tone_map(frame.rgb, frame.alpha, scene.output), scene.output.bits))
            shadings.append(frame.shading)
        first = scenes[0].output
        empty = quantize(tone_map(np.zeros((1, 1, 3)), np.zeros((1, 1)), first), first.bits)
        h, w, _ = tiles[0].shape
        rows = -(-len(tiles) // columns)
        sheet = np.empty(
            (rows * h + (rows - 1) * gap, columns * w + (columns - 1) * gap, empty.shape[2]), empty.dtype
        )
        sheet[...] = empty[0, 0]
        for i, tile in enumerate(tiles):
            y, x = (i // columns) * (h + gap), (i % columns) * (w + gap)
            sheet[y : y + h, x : x + w] = tile
        encode_start = time.perf_counter()
        data = encode_png(sheet, self.config["compress_level"])
        end = time.perf_counter()
        shading = shadings[0] if len(set(shadings)) == 1 else "mixed"
        return {
            "png": data,
            "width": sheet.shape[1],
            "height": sheet.shape[0],
            "shading": shading,
            "variant": f"{len(tiles)} tiles",
            "samples": first.samples,
            "reason": "sheet",
            "timings": {"encode": end - encode_start, "total": end - start},
        }


def worker_main(conn: Connection, config: dict[str, Any]) -> None:
    """The worker process: create the Renderer, then answer jobs until told to stop (or orphaned)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent decides
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # a crash leaves no core file (it may hold uploads)
    sandbox.install()
    logging.basicConfig(level=logging.INFO, format="facet worker %(process)d: %(levelname)s %(message)s")
    try:
        worker = _Worker(config)
    except Exception as exc:
        conn.send({"ok": False, "error": f"{type(exc).__name__}: {exc}"})
        return
    conn.send({"ok": True, "pid": os.getpid()})
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            break  # the parent is gone
        if message is None:
            break
        conn.send(worker.handle(message))
    worker.renderer.release()
