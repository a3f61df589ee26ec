"""The render pool: N worker processes, each owning one GLRenderer (one GL context) for its whole
life (app/pool/child.py); one slot thread per worker feeds it (app/pool/supervisor.py); a bounded
admission queue and the readiness probes (app/pool/policy.py); graceful shutdown. Results go back
to the event loop with ``call_soon_threadsafe``, so the event loop never blocks on a worker.

Meshes: jobs name a mesh by content hash (the sha256 of the file). Built-ins are loaded inside the
worker; an uploaded file's bytes cross the pipe only when the slot has not yet sent that hash to
its current worker.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Iterator
from typing import Any

from prometheus_client import CollectorRegistry
from prometheus_client.core import GaugeMetricFamily, Metric
from prometheus_client.registry import Collector

from app.common.confine import LAYERS as CONFINEMENT_LAYERS
from app.common.errors import FacetError
from app.mesh.isolate import probe as confinement_probe
from app.pool.messages import Image, Job, MeshRef, Reply, Work, retry_later
from app.pool.metrics import PoolMetrics
from app.pool.policy import JobQueue, ProbeSchedule
from app.pool.supervisor import Slot
from app.settings.service import Settings


class WorkerCollector(Collector):
    """Per-worker gauges read when /metrics is scraped: resident memory, open file descriptors,
    renders since start, and the GL objects its renderer holds (from the worker's last reply);
    and which confinement layers this machine gives the parsers (app/mesh/isolate.py)."""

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
        confined = GaugeMetricFamily(
            "facet_parser_confinement", "1: parsers of uploads run under this layer (SECURITY.md)",
            labels=["layer"],
        )
        parse = confinement_probe()
        for layer in CONFINEMENT_LAYERS:
            confined.add_metric([layer], 1.0 if layer in parse.applied else 0.0)
        yield from (rss, fds, renders, gl, confined)


class RenderPool:
    """``start()``, then ``await submit(...)`` from the event loop; ``close()`` drains and stops."""

    def __init__(self, settings: Settings, registry: CollectorRegistry | None = None):
        self.settings = settings
        self.metrics = PoolMetrics(registry)
        self.queue = JobQueue(settings, self.metrics)  # admission is bounded in submit()
        self.probes = ProbeSchedule(settings.readiness_interval_s)
        self.outstanding = 0  # jobs submitted and not yet answered (event-loop thread only)
        self.stopping = threading.Event()
        self.closing = False
        self.slots = [
            Slot(
                i,
                settings,
                self.metrics,
                self.queue,
                self.probes,
                self.stopping,
            ) for i in range(settings.workers)
        ]
        if registry is not None:
            registry.register(WorkerCollector(self.slots))

    def start(self) -> None:
        confinement_probe()  # once, before serving: a missing layer is logged now with its reason
        for slot in self.slots:
            slot.thread.start()

    # -- jobs ------------------------------------------------------------------------------------
    async def submit(
        self,
        work: Work,
        mesh: MeshRef,
        data: bytes | None = None,
        request_id: str | None = None,
        siblings: dict[str, bytes] | None = None,
    ) -> Reply:
        """Run one job on a worker; returns its reply or raises FacetError. ``data`` (and
        ``siblings``, the files an uploaded mesh names) go to a worker that lacks the upload."""
        if self.closing:
            self.metrics.rejected.labels("shutting_down").inc()
            raise retry_later("the server is shutting down", self.settings.retry_after_s)
        loop = asyncio.get_running_loop()
        job = Job(work, mesh, data, loop.create_future(), loop, request_id, siblings=siblings)
        if self.full():
            raise self.queue_full()
        self.outstanding += 1
        try:
            self.queue.put(job)
            reply = await job.future
        finally:
            self.outstanding -= 1
        self._count(reply)
        return reply

    def full(self) -> bool:
        """Every worker busy and the queue full: a new job would be refused."""
        return self.outstanding >= self.settings.queue_size + len(self.slots)

    def queue_full(self) -> FacetError:
        self.metrics.rejected.labels("queue_full").inc()
        return retry_later("the render queue is full; retry later", self.settings.retry_after_s)

    def _count(self, reply: Reply) -> None:
        for cache, hit in (("mesh", reply.mesh_cached), ("gpu", reply.gpu_cached)):
            if hit is not None:
                (self.metrics.cache_hits if hit else self.metrics.cache_misses).labels(cache).inc()
        outcome = reply.outcome
        if isinstance(outcome, Image) and "total" in outcome.timings:
            shading = outcome.shading if outcome.reason != "sheet" else "sheet"
            self.metrics.render_seconds.labels(shading).observe(float(outcome.timings["total"]))

    # -- readiness ----------------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        now = time.monotonic()
        last_ok = self.probes.last_ok
        age = None if last_ok is None else now - last_ok
        alive = sum(1 for s in self.slots if s.state in ("idle", "busy"))
        probe = confinement_probe()
        ready = (
            alive > 0 and age is not None and age <= self.settings.readiness_max_age_s and not self.closing
        )
        return {
            "ready": ready,
            "last_probe_age_s": None if age is None else round(age, 3),
            "last_probe_error": self.probes.last_error,
            "queue_depth": self.queue.qsize(),
            "queue_size": self.settings.queue_size,
            "workers": [s.info() for s in self.slots],
            "parser_confinement": {"applied": probe.applied, "missing": probe.missing},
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
        for job in self.queue.drain():
            job.resolve(retry_later("the server is shutting down", self.settings.retry_after_s))
