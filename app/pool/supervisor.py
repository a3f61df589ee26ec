"""One slot of the render pool: a thread that owns one worker process (app/worker_process.py). It
takes jobs from the pool's shared queue, sends each to its worker and waits for the reply; it
replaces a worker that crashed, overran its deadline, grew past its memory ceiling or faulted
(retrying the job once when configured), recycles it after K renders, and renders the readiness
probe when the pool asks for one."""

from __future__ import annotations

import logging
import queue
import threading
import time
from typing import TYPE_CHECKING, Any

from app.pool.messages import Job, JobError, MeshRef
from app.pool.process import MiB, WorkerDied, WorkerProcess

if TYPE_CHECKING:
    from app.pool.pool import RenderPool

log = logging.getLogger("facet.pool")
PROBE_MESH = "icosphere2"


class Slot:
    """One worker process and the thread that feeds it (everything here runs on that thread)."""

    def __init__(self, pool: RenderPool, index: int):
        self.pool, self.index = pool, index
        self.worker: WorkerProcess | None = None
        self.renders = 0
        self.state = "starting"
        self.sent: set[str] = set()  # upload hashes this worker has been sent
        self.request_id: str | None = None  # of the job being rendered
        self.gl: dict[str, int] = {}  # GL objects the worker's renderer holds, from its last reply
        self.thread = threading.Thread(target=self._run, name=f"facet-slot-{index}", daemon=True)
        self._ids = 0

    @property
    def pid(self) -> int | None:
        return None if self.worker is None else self.worker.pid

    # -- process life --------------------------------------------------------------------------
    def start_worker(self) -> None:
        self.state = "starting"
        try:
            worker = WorkerProcess.spawn(self.index, self.pool.settings)
        except WorkerDied:
            self.state = "failed"
            raise
        self.worker, self.renders, self.sent = worker, 0, set()
        self.state = "idle"
        self.pool.metrics.workers_alive.inc()

    def _discard(self) -> None:
        """Kill the process (if alive) and forget it."""
        if self.worker is None:
            return
        alive = self.state not in ("starting", "failed")
        self.worker.kill()
        if alive:
            self.pool.metrics.workers_alive.dec()
        self.worker = None
        self.state = "stopped"

    def stop_worker(self) -> None:
        if self.worker is not None:
            self.worker.stop()
        self._discard()

    def lose_worker(self, reason: str) -> None:
        """Kill and count a worker that crashed or cannot be trusted; its replacement starts later
        (after the job's answer went out, or before its retry)."""
        self.pool.metrics.restarts.labels(reason).inc()
        log.warning("replacing render worker %s (pid %s): %s", self.index, self.pid, reason)
        self._discard()

    def replace(self, reason: str) -> None:
        self.lose_worker(reason)
        self.start_worker()

    def _replace_quietly(self, reason: str) -> None:
        try:
            self.replace(reason)
        except WorkerDied:
            pass  # the next job tries again

    # -- one job ------------------------------------------------------------------------------------
    def _exchange(self, message: dict[str, Any], deadline: float) -> dict[str, Any]:
        assert self.worker is not None
        return self.worker.exchange(message, deadline, self.pool.settings.worker_rss_limit_mb * MiB)

    def _attempt(self, job: Job) -> dict[str, Any]:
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
        self.note(reply)
        if upload and job.mesh is not None and reply.get("ok"):
            self.sent.add(job.mesh.hash)
        return reply

    def ensure_worker(self) -> None:
        if self.worker is not None and self.worker.alive():
            return
        if self.worker is not None:  # died while idle
            self.pool.metrics.restarts.labels("crash").inc()
            self._discard()
        try:
            self.start_worker()
        except WorkerDied as exc:
            raise JobError(
                503, f"no render worker available: {exc.detail}", headers=self.pool.retry_headers()
            ) from exc

    def note(self, reply: dict[str, Any]) -> None:
        """What every reply reports besides its result: GL objects held, sandbox blocks."""
        self.gl = dict(reply.get("gl") or {})
        for event, _detail in reply.get("blocked") or ():
            self.pool.metrics.sandbox_blocked.labels(event).inc()

    def execute(self, job: Job) -> dict[str, Any]:
        """Run a job, retrying once on a fresh worker when configured. A lost worker is replaced
        before a retry, else after the job's answer (so the error goes out at once)."""
        retried = False
        while True:
            self.ensure_worker()
            self.state = "busy"
            try:
                reply = self._attempt(job)
            except WorkerDied as died:
                self.lose_worker(died.reason)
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
                self.lose_worker("fault")
                if self.pool.settings.retry_crashed and not retried:
                    retried = True
                    continue
            reply["retried"] = retried
            return reply

    def maybe_recycle(self) -> None:
        s = self.pool.settings
        if self.worker is None:
            return
        if self.renders >= s.worker_max_renders:
            reason = "recycle"
        elif self.worker.rss() > s.worker_rss_limit_mb * MiB:
            reason = "rss"
        else:
            return
        self.stop_worker()
        self.pool.metrics.restarts.labels(reason).inc()
        self._start_quietly()

    # -- the thread ---------------------------------------------------------------------------------
    def _run(self) -> None:
        pool = self.pool
        self._start_quietly()
        while True:
            if pool.probe_due() and self.worker is not None:
                self._probe()
            try:
                job = pool.queue.get(timeout=0.2)
            except queue.Empty:
                if pool.stopping.is_set():
                    break
                if self.worker is None or not self.worker.alive():
                    self._restart_quietly()
                continue
            if job.future.cancelled():
                continue
            if time.monotonic() - job.enqueued > pool.settings.queue_timeout_s:
                pool.metrics.rejected.labels("queue_timeout").inc()
                waited = JobError(503, "the job waited too long for a worker", headers=pool.retry_headers())
                job.resolve(waited)
                continue
            pool.metrics.in_flight.inc()
            self.request_id = job.request_id
            try:
                result: dict[str, Any] | JobError = self.execute(job)
            except JobError as exc:
                result = exc
            except Exception as exc:  # a bug here must not kill the slot thread
                log.exception("render slot %s failed", self.index)
                result = JobError(500, f"internal error: {type(exc).__name__}")
            finally:
                pool.metrics.in_flight.dec()
                self.request_id = None
            job.resolve(result)
            self.maybe_recycle()
            if self.worker is None and not pool.stopping.is_set():
                self._start_quietly()  # the one lost during the job: capacity back now
        self.stop_worker()

    def _start_quietly(self) -> None:
        try:
            self.start_worker()
        except WorkerDied as exc:
            log.error("render worker %s could not be started: %s", self.index, exc.detail)

    def _restart_quietly(self) -> None:
        if self.worker is None:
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
            self._ids += 1
            reply = self._exchange(
                {
                    "id": self._ids,
                    "kind": "probe",
                    "mesh": MeshRef(hash="", kind="builtin", name=PROBE_MESH),
                    "data": None,
                    "width": 32,
                    "height": 32,
                },
                time.monotonic() + self.pool.settings.job_deadline_s,
            )
            self.note(reply)
            ok, error = bool(reply.get("ok") and not reply.get("blank")), reply.get("message")
            if reply.get("blank"):
                error = "the probe image was blank"
            if reply.get("fault"):
                self.replace("fault")
        except WorkerDied as died:
            error = died.detail
            self._replace_quietly(died.reason)
        self.pool.probe_done(ok, error)

    def info(self) -> dict[str, Any]:
        return {
            "slot": self.index,
            "pid": self.pid,
            "state": self.state,
            "renders": self.renders,
            "rss_mb": round(self.worker.rss() / MiB, 1) if self.worker is not None else None,
            "request_id": self.request_id,
            "gl_objects": self.gl,
        }
