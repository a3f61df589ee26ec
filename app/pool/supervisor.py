"""One slot of the render pool: a thread that owns one worker process (app/pool/process.py). It
takes jobs from the pool's queue, sends each to its worker and waits for the reply; it replaces a
worker that crashed, overran its deadline, grew past its memory ceiling or faulted (retrying the
job once when configured), recycles it after K renders, and renders the readiness probe when the
schedule says so. Everything it needs (settings, metrics, queue, probe schedule, stop flag) is
handed to it by the pool."""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

from app.common.errors import FacetError
from app.pool.messages import (
    Failed,
    Job,
    MeshRef,
    NeedMesh,
    Probed,
    ProbeWork,
    Reply,
    Request,
    retry_later,
)
from app.pool.metrics import PoolMetrics
from app.pool.policy import JobQueue, ProbeSchedule
from app.pool.process import WorkerDied, WorkerProcess
from app.settings import MiB
from app.settings.service import Settings

log = logging.getLogger("facet.pool")
PROBE_MESH = "icosphere2"


class Slot:
    """One worker process and the thread that feeds it (everything here runs on that thread)."""

    def __init__(
        self,
        index: int,
        settings: Settings,
        metrics: PoolMetrics,
        jobs: JobQueue,
        probes: ProbeSchedule,
        stopping: threading.Event,
    ):
        self.index = index
        self.settings, self.metrics, self.jobs, self.probes, self.stopping = (
            settings, metrics, jobs, probes, stopping
        )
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
            worker = WorkerProcess.spawn(self.index, self.settings)
        except WorkerDied:
            self.state = "failed"
            raise
        self.worker, self.renders, self.sent = worker, 0, set()
        self.state = "idle"
        self.metrics.workers_alive.inc()

    def _discard(self) -> None:
        """Kill the process (if alive) and forget it."""
        if self.worker is None:
            return
        alive = self.state not in ("starting", "failed")
        self.worker.kill()
        if alive:
            self.metrics.workers_alive.dec()
        self.worker = None
        self.state = "stopped"

    def stop_worker(self) -> None:
        if self.worker is not None:
            self.worker.stop()
        self._discard()

    def lose_worker(self, reason: str) -> None:
        """Kill and count a worker that crashed or cannot be trusted; its replacement starts later
        (after the job's answer went out, or before its retry)."""
        self.metrics.restarts.labels(reason).inc()
        log.warning("replacing render worker %s (pid %s): %s", self.index, self.pid, reason)
        self._discard()

    def replace(self, reason: str) -> None:
        self.lose_worker(reason)
        self.start_worker()

    # -- one job ------------------------------------------------------------------------------------
    def _exchange(self, request: Request, deadline: float) -> Reply:
        assert self.worker is not None
        return self.worker.exchange(request, deadline, self.settings.worker_rss_limit_mb * MiB)

    def _request(self, job: Job, data: bytes | None) -> Request:
        self._ids += 1
        return Request(self._ids, job.work, job.mesh, data, job.siblings if data is not None else None)

    def _attempt(self, job: Job) -> Reply:
        upload = job.mesh.kind == "upload"
        send = job.data if upload and job.mesh.hash not in self.sent else None
        deadline = time.monotonic() + self.settings.job_deadline_s
        reply = self._exchange(self._request(job, send), deadline)
        if isinstance(reply.outcome, NeedMesh):  # evicted from the worker's LRU since we sent it
            reply = self._exchange(self._request(job, job.data), deadline)
            reply.mesh_resent = True
        self.note(reply)
        if upload and not isinstance(reply.outcome, Failed):
            self.sent.add(job.mesh.hash)
        return reply

    def ensure_worker(self) -> None:
        if self.worker is not None and self.worker.alive():
            return
        if self.worker is not None:  # died while idle
            self.metrics.restarts.labels("crash").inc()
            self._discard()
        try:
            self.start_worker()
        except WorkerDied as exc:
            raise retry_later(
                f"no render worker available: {exc.detail}", self.settings.retry_after_s
            ) from exc

    def note(self, reply: Reply) -> None:
        """What every reply reports besides its result: GL objects held, sandbox blocks."""
        self.gl = dict(reply.gl)
        for event, _detail in reply.blocked:
            self.metrics.sandbox_blocked.labels(event).inc()

    def execute(self, job: Job) -> Reply:
        """Run a job, retrying once on a fresh worker when configured. A lost worker is replaced
        before a retry, else after the job's answer (so the error goes out at once). A failed
        render raises FacetError."""
        retried = False
        while True:
            self.ensure_worker()
            self.state = "busy"
            try:
                reply = self._attempt(job)
            except WorkerDied as died:
                self.lose_worker(died.reason)
                if died.reason == "crash" and self.settings.retry_crashed and not retried:
                    retried = True
                    continue
                raise FacetError(died.detail, 504 if died.reason == "deadline" else 500) from None
            finally:
                if self.state == "busy":
                    self.state = "idle"
            self.renders += 1
            outcome = reply.outcome
            if isinstance(outcome, Failed) and outcome.fault:  # do not trust the worker's GL state
                self.lose_worker("fault")
                if self.settings.retry_crashed and not retried:
                    retried = True
                    continue
            if isinstance(outcome, Failed):
                raise outcome.error()
            reply.retried = retried
            return reply

    def maybe_recycle(self) -> None:
        s = self.settings
        if self.worker is None:
            return
        if self.renders >= s.worker_max_renders:
            reason = "recycle"
        elif self.worker.rss() > s.worker_rss_limit_mb * MiB:
            reason = "rss"
        else:
            return
        self.stop_worker()
        self.metrics.restarts.labels(reason).inc()
        self._start_quietly()

    # -- the thread ---------------------------------------------------------------------------------
    def _run(self) -> None:
        self._start_quietly()
        while True:
            if self.probes.due() and self.worker is not None:
                self._probe()
            job = self.jobs.next(timeout=0.2)
            if job is None:
                if self.stopping.is_set():
                    break
                if self.worker is None or not self.worker.alive():
                    self._restart_quietly()
                continue
            self._serve(job)
        self.stop_worker()

    def _serve(self, job: Job) -> None:
        self.metrics.in_flight.inc()
        self.request_id = job.request_id
        try:
            result: Reply | FacetError = self.execute(job)
        except FacetError as exc:
            result = exc
        except Exception as exc:  # a bug here must not kill the slot thread
            log.exception("render slot %s failed", self.index)
            result = FacetError(f"internal error: {type(exc).__name__}", 500)
        finally:
            self.metrics.in_flight.dec()
            self.request_id = None
        job.resolve(result)
        self.maybe_recycle()
        if self.worker is None and not self.stopping.is_set():
            self._start_quietly()  # the one lost during the job: capacity back now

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
        except FacetError as exc:
            log.error("render worker %s did not start: %s", self.index, exc.message)

    def _probe(self) -> None:
        if not self.probes.claim():
            return
        ok, error = False, None
        try:
            self._ids += 1
            request = Request(self._ids, ProbeWork(), MeshRef(hash="", kind="builtin", name=PROBE_MESH))
            reply = self._exchange(request, time.monotonic() + self.settings.job_deadline_s)
            self.note(reply)
            outcome = reply.outcome
            if isinstance(outcome, Probed):
                ok = not outcome.blank
                error = "the probe image was blank" if outcome.blank else None
            elif isinstance(outcome, Failed):
                error = outcome.message
                if outcome.fault:
                    self.replace("fault")
        except WorkerDied as died:
            error = died.detail
            try:
                self.replace(died.reason)
            except WorkerDied:
                pass  # the next job tries again
        self.probes.done(ok, error)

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
