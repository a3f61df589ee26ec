"""The connection layer of ``facet serve``: uvicorn's h11 protocol with a header deadline, a cap on
what is read of an oversized body, and a count of the bytes read from connections.

uvicorn times out idle keep-alive connections, but not a client that trickles its request line and
headers (slowloris): such a connection would be held forever. Here every request's head must
arrive within ``FACET_HEADER_TIMEOUT_S`` of its first byte (or of the connection's opening),
else the connection is closed. The body has its own deadline in app/middleware.py.

Bodies: reads are at most 16 KiB, and once a request has sent more than the body limit + 32 KiB
the connection is read no further (the app answers 413 and closes it), so at most the limit plus
48 KiB of an oversized upload is ever read, however fast it is sent.
"""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING, Any

from uvicorn.protocols.http.flow_control import FlowControl
from uvicorn.protocols.http.h11_impl import H11Protocol

if TYPE_CHECKING:
    from app.service.state import Service


READ_SIZE = 16 * 1024
BODY_SLACK = 32 * 1024  # over the body limit: chunked framing of a legitimate upload fits in it


class _CappedFlow(FlowControl):
    """uvicorn's flow control, except that a body over its cap is never read again."""

    capped = False

    def resume_reading(self) -> None:
        if not self.capped:
            super().resume_reading()


class GuardedH11Protocol(H11Protocol):
    header_timeout_s = 10.0
    max_body_bytes = 64 * 1024 * 1024
    service: Service | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._head_timer: asyncio.TimerHandle | None = None
        self._body_read = 0
        super().connection_made(transport)
        self.flow = _CappedFlow(transport)
        if hasattr(transport, "max_size"):
            transport.max_size = READ_SIZE  # asyncio's socket transport: bytes per recv
        self._arm()

    def _arm(self) -> None:
        if self._head_timer is None:
            self._head_timer = self.loop.call_later(self.header_timeout_s, self._head_too_slow)

    def _disarm(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _head_too_slow(self) -> None:
        self._head_timer = None
        if not self.transport.is_closing():
            if self.service is not None:
                self.service.connections_cut.labels("header_timeout").inc()
            self.transport.close()

    def data_received(self, data: bytes) -> None:
        if self.service is not None:
            self.service.bytes_read.inc(len(data))
        before = self.cycle
        if before is None or before.response_complete:
            self._arm()  # these bytes begin a request head
        else:
            self._body_read += len(data)
        super().data_received(data)
        if self.cycle is not before:
            self._disarm()  # h11 parsed the whole head: a new request cycle began
            self._body_read = len(data)  # counting the head too: the cap errs early, never late
        if self._body_read > self.max_body_bytes + BODY_SLACK and isinstance(self.flow, _CappedFlow):
            self.flow.capped = True
            self.flow.pause_reading()

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def on_response_complete(self) -> None:
        self._disarm()  # idle until the next request: uvicorn's keep-alive timeout applies
        if isinstance(self.flow, _CappedFlow) and self.flow.capped:
            self.transport.close()  # the rest of an oversized body is never read
        super().on_response_complete()


def guarded_protocol(service: Service) -> type[Any]:
    """The protocol class for ``uvicorn.run(http=...)``, bound to this service's settings and metrics."""
    return type(
        "FacetH11Protocol",
        (GuardedH11Protocol,),
        {
            "header_timeout_s": service.settings.header_timeout_s,
            "max_body_bytes": service.settings.max_body_bytes,
            "service": service,
        },
    )
