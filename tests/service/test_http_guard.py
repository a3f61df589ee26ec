"""The start-up check of the uvicorn internals that app/service/http_guard.py relies on, and the
protocol ``facet serve`` picks from it: the guarded one on the installed uvicorn, plain ``"h11"``
with one warning when something is missing. No server is started: the behaviour of the guarded
protocol itself is tests/service/test_slow_clients.py."""

from __future__ import annotations

import asyncio
import logging
from unittest import mock

import pytest
from uvicorn.protocols.http.flow_control import FlowControl
from uvicorn.protocols.http.h11_impl import H11Protocol

from app.service import http_guard
from app.service.state import Service
from app.settings.service import Settings


@pytest.fixture(scope="module")
def service() -> Service:
    return Service(Settings(workers=1, header_timeout_s=3.5, max_body_bytes=123_456))


def _warnings(caplog: pytest.LogCaptureFixture) -> list[logging.LogRecord]:
    return [r for r in caplog.records if r.name == "facet.serve" and r.levelno == logging.WARNING]


def test_the_installed_uvicorn_has_every_internal(service: Service, caplog: pytest.LogCaptureFixture) -> None:
    assert http_guard.missing_internals() == []
    with caplog.at_level(logging.WARNING, logger="facet.serve"):
        protocol = http_guard.http_protocol(service)
    assert not isinstance(protocol, str) and issubclass(protocol, http_guard.GuardedH11Protocol)
    assert issubclass(protocol, H11Protocol)
    assert protocol.header_timeout_s == 3.5 and protocol.max_body_bytes == 123_456
    assert protocol.service is service
    assert _warnings(caplog) == []


@pytest.mark.parametrize(
    ("owner", "name", "named"),
    [
        (H11Protocol, "on_response_complete", "H11Protocol.on_response_complete()"),
        (H11Protocol, "data_received", "H11Protocol.data_received()"),
        (FlowControl, "resume_reading", "FlowControl.resume_reading()"),
        # the only code that assigns self.loop: instance attributes are found by disassembly
        (H11Protocol, "__init__", "H11Protocol.loop"),
    ],
)
def test_a_missing_internal_falls_back_to_plain_h11_with_one_warning(
    service: Service,
    caplog: pytest.LogCaptureFixture,
    monkeypatch: pytest.MonkeyPatch,
    owner: type,
    name: str,
    named: str,
) -> None:
    monkeypatch.delattr(owner, name)
    assert named in http_guard.missing_internals()
    with caplog.at_level(logging.WARNING, logger="facet.serve"):
        assert http_guard.http_protocol(service) == "h11"
    [warning] = _warnings(caplog)
    text = warning.getMessage()
    assert named in text and "plain uvicorn h11" in text
    for lost in ("slowloris", "oversized body", "FACET_HEADER_TIMEOUT_S"):
        assert lost in text
    for nginx in ("nginx", "client_header_timeout", "client_body_timeout", "client_max_body_size"):
        assert nginx in text
    assert http_guard.PINNED in text


def test_a_changed_flow_control_constructor_is_noticed(monkeypatch: pytest.MonkeyPatch) -> None:
    def changed(self: FlowControl, transport: asyncio.Transport, limit: int) -> None:
        raise AssertionError("not called")

    monkeypatch.setattr(FlowControl, "__init__", changed)
    assert http_guard.missing_internals() == []  # it still takes the transport first
    monkeypatch.setattr(FlowControl, "__init__", lambda self, *, stream: None)
    assert http_guard.missing_internals() == ["FlowControl(transport)"]


def test_uvicorn_modules_that_do_not_import_fall_back_too(
    service: Service, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(http_guard, "IMPORT_ERROR", "uvicorn.protocols.http.h11_impl (ImportError: gone)")
    assert http_guard.missing_internals() == ["uvicorn.protocols.http.h11_impl (ImportError: gone)"]
    with caplog.at_level(logging.WARNING, logger="facet.serve"):
        assert http_guard.http_protocol(service) == "h11"  # uvicorn's own h11_impl still imports here
    assert len(_warnings(caplog)) == 1


def test_a_transport_without_max_size_is_left_alone(service: Service) -> None:
    """asyncio's private ``max_size`` is set only where the transport has it (another event loop's
    transport, a later asyncio): the connection is served all the same."""
    import uvicorn
    from uvicorn.server import ServerState

    async def app(scope: object, receive: object, send: object) -> None:
        raise AssertionError("no request is made")

    config = uvicorn.Config(app, http="h11", log_config=None)
    config.load()
    loop = asyncio.new_event_loop()
    try:
        protocol_class = http_guard.guarded_protocol(service)
        for has_max_size in (False, True):
            transport = mock.Mock(spec=asyncio.Transport)
            transport.get_extra_info.return_value = None
            transport.is_closing.return_value = False
            if has_max_size:
                transport.max_size = 256 * 1024
            protocol = protocol_class(config=config, server_state=ServerState(), app_state={}, _loop=loop)
            protocol.connection_made(transport)
            assert isinstance(protocol.flow, http_guard._CappedFlow)
            assert protocol._head_timer is not None  # the head deadline is armed
            if has_max_size:
                assert transport.max_size == http_guard.READ_SIZE
            else:
                assert not hasattr(transport, "max_size")
            protocol.connection_lost(None)
            assert protocol._head_timer is None
    finally:
        loop.close()
