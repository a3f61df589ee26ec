"""The render pool: N worker processes ("spawn"), each owning one Renderer (one GL context) for
its whole life; a bounded queue; deadlines; a supervisor that replaces crashed, overrunning and
bloated workers; recycling after K renders; graceful shutdown.

Parent side, one *slot* thread per worker takes jobs from the shared bounded queue, sends them over
a Pipe and waits on the pipe and the process sentinel at once (``multiprocessing.connection.wait``),
so a SIGSEGV/SIGABRT/SIGKILL is seen the moment it happens, a deadline is a wait timeout, and the
event loop never blocks. Results go back to the event loop with ``call_soon_threadsafe``.

Meshes: jobs name a mesh by content hash (the sha256 of the file). Built-ins are loaded inside the
worker; an uploaded file's bytes cross the pipe only when the slot has not yet sent that hash to
its current worker; a worker that has evicted it since answers ``need_mesh`` and gets the bytes again.
Each worker keeps parsed meshes in a ByteLRU, and its Renderer keeps the GPU buffers warm.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
import queue
import signal
import threading
import time
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any, Generic, TypeVar

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from .settings import Settings

log = logging.getLogger("facet.pool")
V = TypeVar("V")
PROBE_MESH = "icosphere2"
WARM_MESH = "teapot"


class ByteLRU(Generic[V]):
    """A least-recently-used map bounded by the sum of the entries' byte sizes (not thread-safe)."""

    def __init__(self, max_bytes: int):
        self.max_bytes = max_bytes
        self.total = 0
        self._items: OrderedDict[str, tuple[V, int]] = OrderedDict()

    def get(self, key: str) -> V | None:
        item = self._items.get(key)
        if item is None:
            return None
        self._items.move_to_end(key)
        return item[0]

    def put(self, key: str, value: V, nbytes: int) -> bool:
        """Store ``value``; evicts the oldest entries to fit. An entry over the whole bound is not kept."""
        if key in self._items:
            self.total -= self._items.pop(key)[1]
        if nbytes > self.max_bytes:
            return False
        self._items[key] = (value, nbytes)
        self.total += nbytes
        while self.total > self.max_bytes:
            _, (_, size) = self._items.popitem(last=False)
            self.total -= size
        return True

    def __contains__(self, key: object) -> bool:
        return key in self._items

    def __len__(self) -> int:
        return len(self._items)

    def items(self) -> Iterator[tuple[str, V]]:
        return ((k, v) for k, (v, _) in self._items.items())


@dataclass(frozen=True)
class MeshRef:
    """Which mesh a job renders: a built-in by name, or an uploaded file by its sha256."""

    hash: str
    kind: str  # "builtin" | "upload"
    name: str
    file_type: str | None = None


class JobError(Exception):
    """A job that did not produce an image: HTTP status, one-line message, the field at fault."""

    def __init__(
        self, status: int, message: str, field: str | None = None, headers: dict[str, str] | None = None
    ):
        super().__init__(message)
        self.status, self.message, self.field = status, message, field
        self.headers = headers or {}


class _WorkerDied(Exception):
    def __init__(self, reason: str, detail: str):
        super().__init__(detail)
        self.reason, self.detail = reason, detail


@dataclass
class _Job:
    kind: str
    payload: dict[str, Any]
    mesh: MeshRef | None
    data: bytes | None
    future: asyncio.Future
    loop: asyncio.AbstractEventLoop
    enqueued: float = field(default_factory=time.monotonic)


class PoolMetrics:
    def __init__(self, registry: CollectorRegistry | None):
        kw: dict[str, Any] = {"registry": registry}
        self.restarts = Counter(
            "facet_worker_restarts", "render workers replaced, by reason", ["reason"], **kw
        )
        self.cache_hits = Counter(
            "facet_cache_hits", "cache hits (etag: 304; mesh: parsed; gpu: buffers)", ["cache"], **kw
        )
        self.cache_misses = Counter("facet_cache_misses", "cache misses", ["cache"], **kw)
        self.render_seconds = Histogram(
            "facet_render_seconds",
            "render time in the worker, by shading mode",
            ["shading"],
            **kw,
            buckets=(0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30),
        )
        self.rejected = Counter("facet_jobs_rejected", "jobs refused before rendering", ["reason"], **kw)
        self.queue_depth = Gauge("facet_queue_depth", "jobs waiting for a worker", **kw)
        self.in_flight = Gauge("facet_jobs_in_flight", "jobs being rendered", **kw)
        self.workers_alive = Gauge("facet_workers_alive", "render worker processes alive", **kw)


def _rss_bytes(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/statm") as handle:
            return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def _exit_text(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return signal.Signals(-code).name
        except ValueError:
            return f"signal {-code}"
    return f"exit status {code}"


class _Slot:
    """One worker process and the thread that feeds it (everything here runs on that thread)."""

    def __init__(self, pool: RenderPool, index: int):
        self.pool, self.index = pool, index
        self.proc: Any = None
        self.conn: Connection | None = None
        self.pid: int | None = None
        self.renders = 0
        self.state = "starting"
        self.sent: set[str] = set()  # upload hashes this worker has been sent
        self.thread = threading.Thread(target=self._run, name=f"facet-slot-{index}", daemon=True)
        self._ids = 0

    # -- process life --------------------------------------------------------------------------
    def start_worker(self) -> None:
        s = self.pool.settings
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe(duplex=True)
        config = {
            "backend": s.gl_backend,
            "gpu_bytes": s.gpu_mesh_cache_bytes,
            "mesh_bytes": s.worker_mesh_cache_bytes,
            "max_triangles": s.max_triangles,
            "compress_level": s.compress_level,
        }
        self.state = "starting"
        proc = ctx.Process(
            target=worker_main, args=(child, config), name=f"facet-worker-{self.index}", daemon=True
        )
        try:
            proc.start()
        except Exception as exc:  # EAGAIN, ENOMEM, a broken interpreter: the slot lives on
            child.close()
            parent.close()
            self.state = "failed"
            raise _WorkerDied("start", f"could not start a worker process: {exc}") from exc
        child.close()
        self.proc, self.conn, self.pid, self.renders, self.sent = proc, parent, proc.pid, 0, set()
        ready = wait([parent, proc.sentinel], timeout=s.worker_start_timeout_s)
        message: dict[str, Any] | None = None
        if parent in ready:
            try:
                message = parent.recv()
            except (EOFError, OSError):
                message = None
        if not message or not message.get("ok"):
            detail = (message or {}).get("error") or f"worker did not start ({_exit_text(proc.exitcode)})"
            self._discard()
            self.state = "failed"
            raise _WorkerDied("start", detail)
        rss_mb = _rss_bytes(proc.pid or 0) / 1048576
        if rss_mb > s.worker_rss_limit_mb:
            self._discard()
            self.state = "failed"
            raise _WorkerDied("start", f"a fresh worker uses {rss_mb:.0f} MB, over the RSS ceiling")
        self.state = "idle"
        self.pool.metrics.workers_alive.inc()

    def _discard(self) -> None:
        """Kill the process (if alive) and forget it."""
        if self.proc is None:
            return
        alive = self.state not in ("starting", "failed")
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        if self.conn is not None:
            self.conn.close()
        if alive:
            self.pool.metrics.workers_alive.dec()
        self.proc = self.conn = self.pid = None
        self.state = "stopped"

    def stop_worker(self) -> None:
        """Graceful: ask the worker to exit, then make sure it has."""
        if self.proc is not None and self.conn is not None:
            try:
                self.conn.send(None)
            except OSError:
                pass
            self.proc.join(5)
        self._discard()

    def replace(self, reason: str) -> None:
        self.pool.metrics.restarts.labels(reason).inc()
        log.warning("replacing render worker %s (pid %s): %s", self.index, self.pid, reason)
        self._discard()
        self.start_worker()

    # -- one exchange ------------------------------------------------------------------------------
    def _exchange(self, message: dict[str, Any], deadline: float) -> dict[str, Any]:
        assert self.proc is not None and self.conn is not None
        limit = self.pool.settings.worker_rss_limit_mb * 1024 * 1024
        try:
            self.conn.send(message)
        except OSError as exc:
            raise _WorkerDied(
                "crash", f"the render worker was gone ({_exit_text(self.proc.exitcode)})"
            ) from exc
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise _WorkerDied("deadline", "the render ran past its deadline; its worker was replaced")
            ready = wait([self.conn, self.proc.sentinel], timeout=min(remaining, 0.1))
            if self.conn in ready:
                try:
                    return self.conn.recv()
                except (EOFError, OSError):
                    pass
            if ready:
                self.proc.join(1)
                raise _WorkerDied(
                    "crash", f"the render worker died during the render ({_exit_text(self.proc.exitcode)})"
                )
            if _rss_bytes(self.proc.pid) > limit:
                raise _WorkerDied("rss", "the render worker grew past its memory ceiling; it was replaced")

    def _attempt(self, job: _Job) -> dict[str, Any]:
        self._ids += 1
        message = {"id": self._ids, "kind": job.kind, "mesh": job.mesh, "data": None, **job.payload}
        upload = job.mesh is not None and job.mesh.kind == "upload"
        if upload and job.mesh is not None and job.mesh.hash not in self.sent:
            message["data"] = job.data
        deadline = time.monotonic() + self.pool.settings.job_deadline_s
        reply = self._exchange(message, deadline)
        if reply.get("need_mesh"):  # evicted from the worker's LRU since we sent it
            message["data"] = job.data
            reply = self._exchange(message, deadline)
            reply["mesh_resent"] = True
        if upload and job.mesh is not None and reply.get("ok"):
            self.sent.add(job.mesh.hash)
        return reply

    def ensure_worker(self) -> None:
        if self.proc is not None and self.proc.is_alive():
            return
        if self.proc is not None:  # died while idle
            self.pool.metrics.restarts.labels("crash").inc()
            self._discard()
        try:
            self.start_worker()
        except _WorkerDied as exc:
            raise JobError(
                503, f"no render worker available: {exc.detail}", headers=self.pool.retry_headers()
            ) from exc

    def execute(self, job: _Job) -> dict[str, Any]:
        retried = False
        while True:
            self.ensure_worker()
            self.state = "busy"
            try:
                reply = self._attempt(job)
            except _WorkerDied as died:
                try:
                    self.replace(died.reason)
                except _WorkerDied:
                    pass  # the next job tries again
                if died.reason == "crash" and self.pool.settings.retry_crashed and not retried:
                    retried = True
                    continue
                status = 504 if died.reason == "deadline" else 500
                raise JobError(status, died.detail) from None
            finally:
                if self.state == "busy":
                    self.state = "idle"
            self.renders += 1
            if reply.get("fault"):  # an unexpected exception in the worker: do not trust its GL state
                try:
                    self.replace("fault")
                except _WorkerDied:
                    pass
                if self.pool.settings.retry_crashed and not retried:
                    retried = True
                    continue
            reply["retried"] = retried
            return reply

    def maybe_recycle(self) -> None:
        s = self.pool.settings
        if self.proc is None:
            return
        if self.renders >= s.worker_max_renders:
            reason = "recycle"
        elif _rss_bytes(self.proc.pid) > s.worker_rss_limit_mb * 1024 * 1024:
            reason = "rss"
        else:
            return
        self.stop_worker()
        self.pool.metrics.restarts.labels(reason).inc()
        try:
            self.start_worker()
        except _WorkerDied as exc:
            log.error("render worker %s could not be restarted: %s", self.index, exc.detail)

    # -- the thread ---------------------------------------------------------------------------------
    def _run(self) -> None:
        pool = self.pool
        try:
            self.start_worker()
        except _WorkerDied as exc:
            log.error("render worker %s did not start: %s", self.index, exc.detail)
        while True:
            if pool.probe_due() and self.proc is not None:
                self._probe()
            try:
                job = pool.queue.get(timeout=0.2)
            except queue.Empty:
                if pool.stopping.is_set():
                    break
                if self.proc is None or not self.proc.is_alive():
                    self._restart_quietly()
                continue
            if job.future.cancelled():
                continue
            if time.monotonic() - job.enqueued > pool.settings.queue_timeout_s:
                pool.metrics.rejected.labels("queue_timeout").inc()
                pool.resolve(
                    job, JobError(503, "the job waited too long for a worker", headers=pool.retry_headers())
                )
                continue
            pool.metrics.in_flight.inc()
            try:
                result: dict[str, Any] | JobError = self.execute(job)
            except JobError as exc:
                result = exc
            except Exception as exc:  # a bug here must not kill the slot thread
                log.exception("render slot %s failed", self.index)
                result = JobError(500, f"internal error: {type(exc).__name__}")
            finally:
                pool.metrics.in_flight.dec()
            pool.resolve(job, result)
            self.maybe_recycle()
        self.stop_worker()

    def _restart_quietly(self) -> None:
        if self.proc is None:
            time.sleep(1.0)  # a worker that failed to start: do not spin
        try:
            self.ensure_worker()
        except JobError as exc:
            log.error("render worker %s did not start: %s", self.index, exc.message)

    def _probe(self) -> None:
        if not self.pool.claim_probe():
            return
        ok, error = False, None
        try:
            payload = {"width": 32, "height": 32}
            job_mesh = MeshRef(hash="", kind="builtin", name=PROBE_MESH)
            self._ids += 1
            reply = self._exchange(
                {"id": self._ids, "kind": "probe", "mesh": job_mesh, "data": None, **payload},
                time.monotonic() + self.pool.settings.job_deadline_s,
            )
            ok, error = bool(reply.get("ok") and not reply.get("blank")), reply.get("message")
            if reply.get("blank"):
                error = "the probe image was blank"
            if reply.get("fault"):
                self.replace("fault")
        except _WorkerDied as died:
            error = died.detail
            try:
                self.replace(died.reason)
            except _WorkerDied:
                pass
        self.pool.probe_done(ok, error)

    def info(self) -> dict[str, Any]:
        return {
            "slot": self.index,
            "pid": self.pid,
            "state": self.state,
            "renders": self.renders,
            "rss_mb": round(_rss_bytes(self.pid) / 1048576, 1) if self.pid else None,
        }


class RenderPool:
    """``start()``, then ``await submit(...)`` from the event loop; ``close()`` drains and stops."""

    def __init__(self, settings: Settings, registry: CollectorRegistry | None = None):
        self.settings = settings
        self.metrics = PoolMetrics(registry)
        self.queue: queue.Queue[_Job] = queue.Queue()  # admission is bounded in submit()
        self.outstanding = 0  # jobs submitted and not yet answered (event-loop thread only)
        self.metrics.queue_depth.set_function(self.queue.qsize)
        self.stopping = threading.Event()
        self.closing = False
        self.slots = [_Slot(self, i) for i in range(settings.workers)]
        self._probe_lock = threading.Lock()
        self._probing = False
        self.last_probe_ok: float | None = None
        self.last_probe_error: str | None = None
        self._next_probe = 0.0

    def start(self) -> None:
        for slot in self.slots:
            slot.thread.start()

    # -- jobs ------------------------------------------------------------------------------------
    def retry_headers(self) -> dict[str, str]:
        return {"Retry-After": str(self.settings.retry_after_s)}

    async def submit(
        self, kind: str, payload: dict[str, Any], mesh: MeshRef | None = None, data: bytes | None = None
    ) -> dict[str, Any]:
        """Run one job on a worker; returns its reply (``ok`` true) or raises JobError."""
        if self.closing:
            self.metrics.rejected.labels("shutting_down").inc()
            raise JobError(503, "the server is shutting down", headers=self.retry_headers())
        loop = asyncio.get_running_loop()
        job = _Job(kind, payload, mesh, data, loop.create_future(), loop)
        if self.outstanding >= self.settings.queue_size + len(self.slots):
            self.metrics.rejected.labels("queue_full").inc()
            raise JobError(503, "the render queue is full; retry later", headers=self.retry_headers())
        self.outstanding += 1
        try:
            self.queue.put_nowait(job)
            reply = await job.future
        finally:
            self.outstanding -= 1
        if not reply.get("ok"):
            raise JobError(int(reply.get("status", 500)), str(reply.get("message")), reply.get("field"))
        self._count(reply)
        return reply

    def _count(self, reply: dict[str, Any]) -> None:
        for cache in ("mesh", "gpu"):
            hit = reply.get(f"{cache}_cached")
            if hit is not None:
                (self.metrics.cache_hits if hit else self.metrics.cache_misses).labels(cache).inc()
        total = (reply.get("timings") or {}).get("total")
        if total is not None:
            self.metrics.render_seconds.labels(str(reply.get("shading", "sheet"))).observe(float(total))

    def resolve(self, job: _Job, result: dict[str, Any] | JobError) -> None:
        """From a slot thread: hand the result to the waiting coroutine."""

        def deliver() -> None:
            if job.future.done():
                return
            if isinstance(result, JobError):
                job.future.set_exception(result)
            else:
                job.future.set_result(result)

        job.loop.call_soon_threadsafe(deliver)

    # -- readiness ----------------------------------------------------------------------------------
    def probe_due(self) -> bool:
        return time.monotonic() >= self._next_probe and not self._probing

    def claim_probe(self) -> bool:
        with self._probe_lock:
            if self._probing or time.monotonic() < self._next_probe:
                return False
            self._probing = True
            return True

    def probe_done(self, ok: bool, error: str | None) -> None:
        with self._probe_lock:
            now = time.monotonic()
            if ok:
                self.last_probe_ok, self.last_probe_error = now, None
            else:
                self.last_probe_error = error or "the probe failed"
            self._next_probe = now + (self.settings.readiness_interval_s if ok else 1.0)
            self._probing = False

    def status(self) -> dict[str, Any]:
        now = time.monotonic()
        age = None if self.last_probe_ok is None else now - self.last_probe_ok
        alive = sum(1 for s in self.slots if s.state in ("idle", "busy"))
        ready = (
            alive > 0 and age is not None and age <= self.settings.readiness_max_age_s and not self.closing
        )
        return {
            "ready": ready,
            "last_probe_age_s": None if age is None else round(age, 3),
            "last_probe_error": self.last_probe_error,
            "queue_depth": self.queue.qsize(),
            "queue_size": self.settings.queue_size,
            "workers": [s.info() for s in self.slots],
        }

    # -- shutdown -----------------------------------------------------------------------------------
    def close(self, timeout: float | None = None) -> None:
        """Refuse new jobs, let the slots finish the queued and running ones, stop the workers."""
        self.closing = True
        end = time.monotonic() + (self.settings.shutdown_timeout_s if timeout is None else timeout)
        while not self.queue.empty() and time.monotonic() < end:
            time.sleep(0.05)
        self.stopping.set()
        for slot in self.slots:
            slot.thread.join(max(0.1, end - time.monotonic()) + 6)
        while True:
            try:
                job = self.queue.get_nowait()
            except queue.Empty:
                break
            self.resolve(job, JobError(503, "the server is shutting down", headers=self.retry_headers()))


# ------------------------------------------------------------------------ inside a worker process


class _NeedMesh(Exception):
    pass


def _reply_error(status: int, message: str, field: str | None = None) -> dict[str, Any]:
    return {"ok": False, "status": status, "message": message, "field": field}


class _Worker:
    """Lives in the worker process: one Renderer, a parsed-mesh LRU, one job at a time."""

    def __init__(self, config: dict[str, Any]):
        from .renderer import Renderer

        self.config = config
        self.renderer = Renderer(config["backend"], mesh_cache_bytes=config["gpu_bytes"])
        self.meshes: ByteLRU[Any] = ByteLRU(config["mesh_bytes"])
        self.builtins_seen: set[str] = set()
        self._warm_up()

    def _warm_up(self) -> None:
        """Compile the program and allocate the target of the default request (GET /v1/render/teapot)."""
        from .meshes import load_builtin
        from .pipeline import render_png
        from .scene import Scene

        try:
            render_png(self.renderer, Scene(), load_builtin(WARM_MESH), self.config["compress_level"])
        except Exception:  # a missing built-in must not stop the worker; the probe reports real trouble
            log.exception("warm-up render failed")

    def _mesh(self, ref: MeshRef, data: bytes | None) -> tuple[Any, bool]:
        from .meshes import load_builtin, load_mesh

        if ref.kind == "builtin":
            seen = ref.name in self.builtins_seen
            self.builtins_seen.add(ref.name)
            return load_builtin(ref.name), seen
        mesh = self.meshes.get(ref.hash)
        if mesh is not None:
            return mesh, True
        if data is None:
            raise _NeedMesh
        mesh = load_mesh(
            data, file_type=ref.file_type, name=ref.name, max_triangles=self.config["max_triangles"]
        )
        size = sum(a.nbytes for a in (mesh.vertices, mesh.faces, mesh.normals) if a is not None)
        self.meshes.put(ref.hash, mesh, size)
        return mesh, False

    def handle(self, message: dict[str, Any]) -> dict[str, Any]:
        from .meshes import MeshError

        kind = message["kind"]
        try:
            mesh, cached = self._mesh(message["mesh"], message.get("data"))
        except _NeedMesh:
            return {"id": message["id"], "need_mesh": True}
        except MeshError as exc:
            return {"id": message["id"], **_reply_error(exc.status, exc.message, "mesh")}
        hits = self.renderer.mesh_cache_hits
        try:
            reply = getattr(self, f"_do_{kind}")(message, mesh)
        except MeshError as exc:
            return {"id": message["id"], **_reply_error(exc.status, exc.message, "mesh")}
        except Exception as exc:
            log.exception("render failed")
            error = _reply_error(500, f"render failed: {type(exc).__name__}: {exc}")
            return {"id": message["id"], **error, "fault": True}  # GL state may be broken: replace me
        info = {
            "hash": mesh.content_hash,
            "name": mesh.name,
            "triangles": mesh.triangle_count,
            "vertices": int(len(mesh.vertices)),
            "closed": mesh.closed,
        }
        gpu_cached = self.renderer.mesh_cache_hits > hits if kind != "parse" else None
        return {
            "id": message["id"],
            "ok": True,
            "mesh_cached": cached,
            "gpu_cached": gpu_cached,
            "mesh": info,
            **reply,
        }

    def _do_parse(self, message: dict[str, Any], mesh: Any) -> dict[str, Any]:
        return {}

    def _do_render(self, message: dict[str, Any], mesh: Any) -> dict[str, Any]:
        from .pipeline import render_png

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
        from .scene import Output, Scene

        scene = Scene(output=Output(width=message["width"], height=message["height"], samples=1))
        frame = self.renderer.render(scene, mesh)
        return {"blank": not (float(frame.alpha.max()) > 0.0 and float(frame.rgb.max()) > 0.0)}

    def _do_sheet(self, message: dict[str, Any], mesh: Any) -> dict[str, Any]:
        import numpy as np

        from .auto import choose_shading
        from .png import encode_png
        from .tone import quantize, tone_map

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
