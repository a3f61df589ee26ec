"""The global budget of request-body bytes in flight (``FACET_UPLOAD_BUDGET_BYTES``), like the
render queue's shedding: a request whose body would pass it is answered 503 with ``Retry-After``
and its connection closed, before its bytes are held.

A body with a declared ``Content-Length`` reserves it all when its head arrives (refused at once,
nothing of it read); a chunked body reserves its bytes as they arrive (refused mid-stream). What a
request reserved is returned when its answer is complete, since its bytes (the multipart parts, the
upload handed to a worker) live as long as the request. One event loop runs the edge, so a check
and its reservation happen without a yield between them."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge

from app.common.errors import FacetError


class UploadBudget:
    """Bytes reserved by the request bodies in flight, at most ``limit`` together."""

    def __init__(self, limit: int, retry_after_s: int, registry: CollectorRegistry):
        self.limit, self.retry_after_s, self.reserved, self.most = limit, retry_after_s, 0, 0
        self.in_flight = Gauge(
            "facet_body_bytes_in_flight", "request body bytes held by requests in flight", registry=registry
        )
        self.peak = Gauge(
            "facet_body_bytes_in_flight_max", "the most request body bytes held at once", registry=registry
        )
        self.refused = Counter(
            "facet_body_budget_refused", "requests refused (503) for the body-bytes budget", registry=registry
        )

    def take(self, nbytes: int) -> bool:
        """Reserve ``nbytes`` if the budget has them (False: refused, nothing reserved)."""
        if nbytes <= 0:
            return True
        if self.reserved + nbytes > self.limit:
            self.refused.inc()
            return False
        self.reserved += nbytes
        self.in_flight.set(self.reserved)
        if self.reserved > self.most:
            self.most = self.reserved
            self.peak.set(self.most)
        return True

    def give_back(self, nbytes: int) -> None:
        self.reserved = max(0, self.reserved - nbytes)
        self.in_flight.set(self.reserved)

    def spent(self) -> FacetError:
        """The 503 of a body the budget cannot hold (its connection is closed: ``Connection: close``)."""
        return FacetError(
            f"the server holds its limit of {self.limit} bytes of request bodies in flight; retry later",
            503,
            "body",
            {"Retry-After": str(self.retry_after_s), "Connection": "close"},
        )


class BodyAccount:
    """One request's reservation: what its declared length reserved, and what arrived beyond it."""

    def __init__(self, budget: UploadBudget):
        self.budget, self.held = budget, 0

    def reserve_declared(self, declared: int) -> bool:
        ok = self.budget.take(declared)
        if ok:
            self.held += declared
        return ok

    def arrived(self, total_received: int) -> bool:
        """``total_received`` bytes of the body have arrived: reserve what passes the reservation
        (False: the budget cannot hold them, the body is refused)."""
        extra = total_received - self.held
        if extra <= 0:
            return True
        if not self.budget.take(extra):
            return False
        self.held += extra
        return True

    def release(self) -> None:
        self.budget.give_back(self.held)
        self.held = 0
