"""The render pool: N worker processes, each owning one Renderer (one GL context) for its whole
life (app/worker.py); one slot thread per worker feeds it (app/slot.py); a bounded admission
queue; readiness probes; graceful shutdown. Results go back to the event loop with
``call_soon_threadsafe``, so the event loop never blocks on a worker.

Meshes: jobs name a mesh by content hash (the sha256 of the file). Built-ins are loaded inside the
worker; an uploaded file's bytes cross the pipe only when the slot has not yet sent that hash to
its current worker.
"""

from __future__ import annotations

import asyncio
import queue
import threading
import time
from collections.abc import Iterator
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram
from prometheus_client.core import GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

from app.pool.messages import Job, JobError, MeshRef
from app.pool.supervisor import Slot
from app.settings import Settings

__all__ = ["JobError", "MeshRef", "PoolMetrics", "RenderPool"]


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
        self.sandbox_blocked = Counter(
            "facet_sandbox_blocked", "file opens, connections, processes refused while parsing uploads",
            ["event"], **kw,
        )


class WorkerCollector(Collector):
    """Per-worker gauges read when /metrics is scraped: resident memory, open file descriptors,
    renders since start, and the GL objects its renderer holds (from the worker's last reply)."""

    def __init__(self, slots: list[Slot]):
        self.slots = slots

    def collect(self) -> Iterator[Metric]:
        rss = GaugeMetricFamily("facet_worker_rss_bytes", "resident memory of each worker", labels=["slot"])
        fds = GaugeMetricFamily("facet_worker_open_fds", "open file descriptors per worker", labels=["slot"])
        renders = GaugeMetricFamily("facet_worker_renders", "jobs since the worker started", labels=["slot"])
        gl = GaugeMetricFamily(
            "facet_worker_gl_objects", "GL objects held by each worker's renderer", labels=["slot", "kind"]
        )
        for slot in self.slots:
            worker, label = slot.worker, str(slot.index)
            if worker is None:
                continue
            rss.add_metric([label], worker.rss())
            fds.add_metric([label], worker.open_fds())
            renders.add_metric([label], slot.renders)
            for kind, count in sorted(slot.gl.items()):
                gl.add_metric([label, kind], count)
        yield from (rss, fds, renders, gl)


class RenderPool:
    """``start()``, then ``await submit(...)`` from the event loop; ``close()`` drains and stops."""

    def __init__(self, settings: Settings, registry: CollectorRegistry | None = None):
        self.settings = settings
        self.metrics = PoolMetrics(registry)
        self.queue: queue.Queue[Job] = queue.Queue()  # admission is bounded in submit()
        self.outstanding = 0  # jobs submitted and not yet answered (event-loop thread only)
        self.metrics.queue_depth.set_function(self.queue.qsize)
        self.stopping = threading.Event()
        self.closing = False
        self.slots = [Slot(self, i) for i in range(settings.workers)]
        if registry is not None:
            registry.register(WorkerCollector(self.slots))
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
        self,
        kind: str,
        payload: dict[str, Any],
        mesh: MeshRef | None = None,
        data: bytes | None = None,
        request_id: str | None = None,
    ) -> dict[str, Any]:
        """Run one job on a worker; returns its reply (``ok`` true) or raises JobError."""
        if self.closing:
            self.metrics.rejected.labels("shutting_down").inc()
            raise JobError(503, "the server is shutting down", headers=self.retry_headers())
        loop = asyncio.get_running_loop()
        job = Job(kind, payload, mesh, data, loop.create_future(), loop, request_id)
        if self.full():
            raise self.queue_full()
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

    def full(self) -> bool:
        """Every worker busy and the queue full: a new job would be refused."""
        return self.outstanding >= self.settings.queue_size + len(self.slots)

    def queue_full(self) -> JobError:
        self.metrics.rejected.labels("queue_full").inc()
        return JobError(503, "the render queue is full; retry later", headers=self.retry_headers())

    def _count(self, reply: dict[str, Any]) -> None:
        for cache in ("mesh", "gpu"):
            hit = reply.get(f"{cache}_cached")
            if hit is not None:
                (self.metrics.cache_hits if hit else self.metrics.cache_misses).labels(cache).inc()
        total = (reply.get("timings") or {}).get("total")
        if total is not None:
            self.metrics.render_seconds.labels(str(reply.get("shading", "sheet"))).observe(float(total))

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
            job.resolve(JobError(503, "the server is shutting down", headers=self.retry_headers()))
