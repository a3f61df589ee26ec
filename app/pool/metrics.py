"""The render pool's Prometheus metrics (registered on the service's registry). Every label value
is the server's own word (a restart reason, a cache, a shading mode); the one a worker reports, a
sandbox event, is kept to the audit hook's closed set, so even a subverted parser adds no series."""

from __future__ import annotations

from typing import Any

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram

from app.mesh.sandbox import NETWORK_EVENTS, PROCESS_EVENTS

SANDBOX_EVENTS = frozenset({"open"}) | NETWORK_EVENTS | PROCESS_EVENTS


class ClosedLabelCounter:
    """A one-label counter whose label values outside ``allowed`` are counted as ``other``."""

    def __init__(self, counter: Counter, allowed: frozenset[str]):
        self.counter, self.allowed = counter, allowed

    def labels(self, value: str) -> Counter:
        return self.counter.labels(value if value in self.allowed else "other")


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
        self.sandbox_blocked = ClosedLabelCounter(
            Counter(
                "facet_sandbox_blocked", "file opens, connections, processes refused while parsing uploads",
                ["event"], **kw,
            ),
            SANDBOX_EVENTS,
        )
