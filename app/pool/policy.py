"""The pool's policies, owned by the pool and handed to its slots: the job queue (with the
queue-timeout rule: a job that waited too long is answered 503, not rendered) and the schedule
of readiness probes (one slot at a time renders a probe, every ``readiness_interval_s``)."""

from __future__ import annotations

import queue
import threading
import time

from app.pool.messages import Job, retry_later
from app.pool.metrics import PoolMetrics
from app.settings.service import Settings


class JobQueue:
    """The jobs waiting for a slot. Admission is bounded by the pool (RenderPool.full)."""

    def __init__(self, settings: Settings, metrics: PoolMetrics):
        self.settings, self.metrics = settings, metrics
        self._queue: queue.Queue[Job] = queue.Queue()
        metrics.queue_depth.set_function(self._queue.qsize)

    def put(self, job: Job) -> None:
        self._queue.put_nowait(job)

    def qsize(self) -> int:
        return self._queue.qsize()

    def empty(self) -> bool:
        return self._queue.empty()

    def next(self, timeout: float) -> Job | None:
        """The next job worth rendering, or None after ``timeout`` seconds. Cancelled jobs are
        dropped; jobs that waited past ``queue_timeout_s`` are answered 503 here."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                job = self._queue.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                return None
            if job.future.cancelled():
                continue
            if time.monotonic() - job.enqueued > self.settings.queue_timeout_s:
                self.metrics.rejected.labels("queue_timeout").inc()
                job.resolve(retry_later("the job waited too long for a worker", self.settings.retry_after_s))
                continue
            return job

    def drain(self) -> list[Job]:
        """Take every waiting job (at shutdown)."""
        jobs = []
        while True:
            try:
                jobs.append(self._queue.get_nowait())
            except queue.Empty:
                return jobs


class ProbeSchedule:
    """When the next readiness probe is due, who renders it, and the last result."""

    def __init__(self, interval_s: float, retry_s: float = 1.0):
        self.interval_s, self.retry_s = interval_s, retry_s
        self._lock = threading.Lock()
        self._probing = False
        self._next = 0.0
        self.last_ok: float | None = None  # time.monotonic() of the last good probe
        self.last_error: str | None = None

    def due(self) -> bool:
        return time.monotonic() >= self._next and not self._probing

    def claim(self) -> bool:
        """True for the one caller that should render the probe now."""
        with self._lock:
            if self._probing or time.monotonic() < self._next:
                return False
            self._probing = True
            return True

    def done(self, ok: bool, error: str | None) -> None:
        with self._lock:
            now = time.monotonic()
            if ok:
                self.last_ok, self.last_error = now, None
            else:
                self.last_error = error or "the probe failed"
            self._next = now + (self.interval_s if ok else self.retry_s)
            self._probing = False
