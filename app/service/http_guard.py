"""The connection layer of ``facet serve``: uvicorn's h11 protocol with a header deadline, a cap on
what is read of an oversized body, a send timeout, a cap on open connections, and a count of the
bytes read from connections.

uvicorn times out idle keep-alive connections, but not a client that trickles its request line and
headers (slowloris): such a connection would be held forever. Here every request's head must
arrive within ``FACET_HEADER_TIMEOUT_S`` of its first byte (or of the connection's opening),
else the connection is closed. The body has its own deadline in app/middleware.py.

Bodies: reads are at most 16 KiB, and once a request has sent more than the body limit + 32 KiB
the connection is read no further (the app answers 413 and closes it), so at most the limit plus
48 KiB of an oversized upload is ever read, however fast it is sent.

Sending: once the write buffer passes its high-water mark (``pause_writing``), or a connection
closes with bytes unsent, the client has ``FACET_SEND_TIMEOUT_S`` to take them in (the buffer back
at its low-water mark: ``resume_writing``), else the connection is aborted. Past
``FACET_MAX_CONNECTIONS`` open at once, a new connection is answered 503 at accept and closed.

Fragile internals. This module subclasses uvicorn's non-public ``H11Protocol``
(``uvicorn.protocols.http.h11_impl``) and ``FlowControl`` (``uvicorn.protocols.http.flow_control``)
and relies on: the methods ``H11Protocol.connection_made``, ``connection_lost``, ``data_received``,
``on_response_complete``, ``pause_writing`` and ``resume_writing``; the instance attributes
``H11Protocol.cycle`` (a new ``RequestResponseCycle`` once h11 has parsed a head), ``flow`` (the
``FlowControl`` that the cycles are given, replaced here by ``_CappedFlow``), ``transport``,
``loop`` and ``connections`` (the server's set of open connections);
``RequestResponseCycle.response_complete``; and ``FlowControl(transport)`` with
``pause_reading``/``resume_reading``. pyproject.toml pins uvicorn to the range this is tested with.
``missing_internals()`` checks all of it at start-up (``facet serve``: ``http_protocol()``); if
anything is missing, one warning names it and the server runs plain uvicorn h11 instead, without
the head deadline, the read cap and the send timeout (the app's own 413 and 408 on the body still
apply, and uvicorn's ``limit_concurrency`` caps connections): put nginx in front with
``client_header_timeout``, ``client_body_timeout``, ``send_timeout`` and ``client_max_body_size``.
The check sees names, not behaviour: tests/service/test_slow_clients.py tests the behaviour.

The size of each read is asyncio's private ``max_size`` of its socket transport; it is set only
where the transport has it (``hasattr``), so another event loop or a later asyncio reads in its own
sizes and the cap holds one read later (the limit + 32 KiB + one read).
"""

from __future__ import annotations

import asyncio
import dis
import inspect
import logging
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

try:
    from uvicorn.protocols.http.flow_control import FlowControl
    from uvicorn.protocols.http.h11_impl import H11Protocol, RequestResponseCycle

    IMPORT_ERROR: str | None = None
except ImportError as exc:  # a uvicorn outside the pinned range: missing_internals() says so
    IMPORT_ERROR = f"uvicorn.protocols.http.h11_impl / flow_control ({type(exc).__name__}: {exc})"
    H11Protocol = FlowControl = RequestResponseCycle = object  # type: ignore[misc,assignment]

if TYPE_CHECKING:
    from app.service.state import Service

log = logging.getLogger("facet.serve")

# what the classes below rely on in uvicorn's non-public classes (see the module's docstring)
METHODS: dict[str, tuple[str, ...]] = {
    "H11Protocol": (
        "connection_made",
        "connection_lost",
        "data_received",
        "on_response_complete",
        "pause_writing",
        "resume_writing",
    ),
    "FlowControl": ("pause_reading", "resume_reading"),
}
INSTANCE_ATTRIBUTES: dict[str, tuple[str, ...]] = {
    "H11Protocol": ("cycle", "flow", "transport", "loop", "connections"),
    "RequestResponseCycle": ("response_complete",),
}
PINNED = "uvicorn>=0.27,<0.58"  # as pyproject.toml pins it: the range this module is tested with
FALLBACK_HTTP = "h11"  # uvicorn's own h11 protocol, as uvicorn.run(http="h11") builds it

READ_SIZE = 16 * 1024
BODY_SLACK = 32 * 1024  # over the body limit: chunked framing of a legitimate upload fits in it
_BODY = b'{"status":503,"message":"too many open connections; retry later","field":null,"request_id":null}'
OVER_CAPACITY = (  # the whole answer to a connection past the cap, written at accept (% Retry-After)
    b"HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\nretry-after: %d\r\n"
    b"connection: close\r\ncontent-length: " + str(len(_BODY)).encode() + b"\r\n\r\n" + _BODY
)


class _CappedFlow(FlowControl):
    """uvicorn's flow control, except that a body over its cap is never read again."""

    capped = False

    def resume_reading(self) -> None:
        if not self.capped:
            super().resume_reading()


class GuardedH11Protocol(H11Protocol):
    header_timeout_s = 10.0
    max_body_bytes = 64 * 1024 * 1024
    send_timeout_s = 30.0
    max_connections = 512
    retry_after_s = 1
    service: Service | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        self._head_timer: asyncio.TimerHandle | None = None
        self._send_timer: asyncio.TimerHandle | None = None
        self._body_read = 0
        super().connection_made(transport)
        self.flow = _CappedFlow(transport)
        if hasattr(transport, "max_size"):
            transport.max_size = READ_SIZE  # asyncio's socket transport: bytes per recv
        if len(self.connections) > self.max_connections:
            self._refuse_over_capacity()
            return
        self._arm()

    def _cut(self, reason: str) -> None:
        if self.service is not None:
            self.service.connections_cut.labels(reason).inc()

    def _refuse_over_capacity(self) -> None:
        self._cut("connection_cap")
        self.transport.write(OVER_CAPACITY % self.retry_after_s)
        self.transport.close()
        self._arm_send()  # a client that never reads its 503 is aborted like any other

    def _arm_timer(self, name: str, seconds: float, fire: Callable[[], None]) -> None:
        """Start the deadline kept in attribute ``name`` unless it runs already."""
        if getattr(self, name) is None:
            setattr(self, name, self.loop.call_later(seconds, fire))

    def _disarm_timer(self, name: str) -> None:
        handle: asyncio.TimerHandle | None = getattr(self, name)
        if handle is not None:
            handle.cancel()
            setattr(self, name, None)

    def _arm_send(self) -> None:
        self._arm_timer("_send_timer", self.send_timeout_s, self._send_too_slow)

    def _disarm_send(self) -> None:
        self._disarm_timer("_send_timer")

    def _send_too_slow(self) -> None:
        self._send_timer = None
        self._cut("send_timeout")
        self.transport.abort()  # the unsent bytes are dropped, the connection_lost follows

    def pause_writing(self) -> None:
        super().pause_writing()
        self._arm_send()

    def resume_writing(self) -> None:
        self._disarm_send()
        super().resume_writing()

    def _arm(self) -> None:
        self._arm_timer("_head_timer", self.header_timeout_s, self._head_too_slow)

    def _disarm(self) -> None:
        self._disarm_timer("_head_timer")

    def _head_too_slow(self) -> None:
        self._head_timer = None
        if not self.transport.is_closing():
            self._cut("header_timeout")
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
        self._disarm_send()
        super().connection_lost(exc)

    def on_response_complete(self) -> None:
        self._disarm()  # idle until the next request: uvicorn's keep-alive timeout applies
        if isinstance(self.flow, _CappedFlow) and self.flow.capped:
            self.transport.close()  # the rest of an oversized body is never read
        if self.transport.is_closing() and self.transport.get_write_buffer_size() > 0:
            self._arm_send()  # closing with bytes unsent: the client must take them in time
        super().on_response_complete()


def guarded_protocol(service: Service) -> type[Any]:
    """The protocol class for ``uvicorn.run(http=...)``, bound to this service's settings and metrics."""
    return type(
        "FacetH11Protocol",
        (GuardedH11Protocol,),
        {
            "header_timeout_s": service.settings.header_timeout_s,
            "max_body_bytes": service.settings.max_body_bytes,
            "send_timeout_s": service.settings.send_timeout_s,
            "max_connections": service.settings.max_connections,
            "retry_after_s": service.settings.retry_after_s,
            "service": service,
        },
    )


def _uvicorn_classes(cls: type) -> list[type]:
    """``cls`` and its bases from uvicorn (not asyncio.Protocol's no-op methods, not object)."""
    return [k for k in cls.__mro__ if k.__module__.split(".")[0] == "uvicorn"]


def _defines(cls: type, method: str) -> bool:
    return any(callable(vars(k).get(method)) for k in _uvicorn_classes(cls))


def _assigned_attributes(cls: type) -> set[str]:
    """The attribute names that the code of ``cls`` (and its uvicorn bases) assigns, found by
    disassembly (so it works without the source): instance attributes have no other trace."""
    names: set[str] = set()
    for klass in _uvicorn_classes(cls):
        for member in vars(klass).values():
            code = getattr(getattr(member, "__func__", member), "__code__", None)
            if code is not None:
                names.update(i.argval for i in dis.get_instructions(code) if i.opname == "STORE_ATTR")
    return names


def missing_internals() -> list[str]:
    """What ``GuardedH11Protocol`` relies on that the installed uvicorn lacks (empty: all there)."""
    if IMPORT_ERROR is not None:
        return [IMPORT_ERROR]
    classes: dict[str, type] = {
        "H11Protocol": H11Protocol,
        "FlowControl": FlowControl,
        "RequestResponseCycle": RequestResponseCycle,
    }
    missing = [
        f"{name}.{method}()"
        for name, methods in METHODS.items()
        for method in methods
        if not _defines(classes[name], method)
    ]
    for name, attributes in INSTANCE_ATTRIBUTES.items():
        assigned = _assigned_attributes(classes[name])
        missing += [f"{name}.{attribute}" for attribute in attributes if attribute not in assigned]
    try:
        parameters = list(inspect.signature(FlowControl).parameters)
    except (TypeError, ValueError):
        parameters = []
    if parameters[:1] != ["transport"]:
        missing.append("FlowControl(transport)")
    return missing


def fallback_warning(missing: list[str]) -> str:
    """The one start-up warning when uvicorn lacks what this module relies on."""
    try:
        from uvicorn import __version__ as version
    except ImportError:
        version = "?"
    return (
        f"facet: warning: uvicorn {version} lacks internals that app/service/http_guard.py relies on "
        f"({', '.join(missing)}); serving with plain uvicorn h11 instead. Lost: the slowloris deadline "
        "on request heads (FACET_HEADER_TIMEOUT_S), the cap on what is read of an oversized body "
        "(the app still answers 413 past FACET_MAX_BODY_BYTES and 408 past FACET_BODY_TIMEOUT_S), the "
        "send timeout (FACET_SEND_TIMEOUT_S; FACET_MAX_CONNECTIONS still holds, as uvicorn's "
        "limit_concurrency), and the connection byte and cut counters in /metrics. Put nginx in front "
        "of Facet with client_header_timeout, client_body_timeout, send_timeout and "
        "client_max_body_size, or install "
        f"{PINNED!r} (the range pyproject.toml pins)."
    )


def http_protocol(service: Service) -> type[Any] | str:
    """What ``facet serve`` passes as ``uvicorn.run(http=...)``: the guarded protocol, or, when the
    installed uvicorn lacks an internal it relies on, plain ``"h11"`` after one warning."""
    missing = missing_internals()
    if not missing:
        return guarded_protocol(service)
    log.warning(fallback_warning(missing))
    try:
        import uvicorn.protocols.http.h11_impl  # noqa: F401
    except ImportError:
        return "auto"  # not even uvicorn's own h11 protocol imports: let uvicorn pick what it has
    return FALLBACK_HTTP
