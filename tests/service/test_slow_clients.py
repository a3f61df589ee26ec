"""Slow and oversized clients, on raw sockets against a real server (header deadline 1 s, body
deadline 1.5 s, body limit 256 KiB): a client trickling its request head, or sending nothing, is
disconnected after the header deadline; one trickling its body gets a 408 and is disconnected after
the body deadline; meanwhile other clients' renders succeed promptly. A chunked upload over the
limit is stopped after at most the limit + 64 KiB read by the server (its own counters in /metrics:
bytes the app received, and bytes read from all connections)."""

from __future__ import annotations

import re
import socket
import time
from concurrent.futures import ThreadPoolExecutor

import pytest

from tests.pool.test_crash import Background
from tests.server import Server
from tests.service.test_edge import read_all

HEADER_S, BODY_S, LIMIT = 1.0, 1.5, 256 * 1024
# The deadlines are the server's own timers on its event loop (no render runs there), so a cut-off
# is late only by scheduling: 0.00-0.04 s late measured on a loaded 2-core machine (an image build
# and other suites beside it), against SLACK_S. Others' renders meanwhile: median 37-40 ms, max 148
# ms, against PROMPT_S; a server blocked by the slow clients would hold them a deadline or more.
SLACK_S = 1.5
PROMPT_S = 2.0


@pytest.fixture(scope="module")
def server():
    env = {
        "FACET_WORKERS": "1",
        "FACET_ACCESS_LOG": "false",
        "FACET_HEADER_TIMEOUT_S": str(HEADER_S),
        "FACET_BODY_TIMEOUT_S": str(BODY_S),
        "FACET_MAX_BODY_BYTES": str(LIMIT),
    }
    with Server(env) as running:
        yield running


def connect(server: Server) -> socket.socket:
    return socket.create_connection(("127.0.0.1", server.port), timeout=10)


def closed_after(sock: socket.socket, trickle: bytes, every: float, limit: float) -> tuple[float, bytes]:
    """Send ``trickle`` one byte per ``every`` s until the server closes; (seconds, what it sent)."""
    start, received, i = time.monotonic(), b"", 0
    sock.settimeout(every)
    while time.monotonic() - start < limit:
        try:
            if trickle:
                sock.send(trickle[i % len(trickle) : i % len(trickle) + 1])
                i += 1
            data = sock.recv(65536)
            if not data:
                break
            received += data
        except TimeoutError:
            continue
        except OSError:  # reset or broken pipe: closed
            break
    sock.close()
    return time.monotonic() - start, received


def others(server: Server) -> Background:
    """Small renders from another client while the slow ones hold their connections."""
    return Background(server, pause=0.05)


def assert_served(background: Background) -> None:
    seconds = sorted(t for _, t in background.results)
    print(f"\nothers' renders: {len(seconds)}, median {seconds[len(seconds) // 2] * 1e3:.0f} ms, "
          f"max {seconds[-1] * 1e3:.0f} ms")
    assert len(background.results) >= 5
    assert {status for status, _ in background.results} == {200}
    assert seconds[-1] < PROMPT_S


def test_trickled_heads_and_idle_connections_are_cut_off(server):
    head = b"GET /v1/render/cube HTTP/1.1\r\nHost: x\r\nX-Slow: " + b"a" * 100
    with others(server) as background, ThreadPoolExecutor(12) as pool:
        trickling = [pool.submit(closed_after, connect(server), head, 0.1, 10) for _ in range(10)]
        idle = [pool.submit(closed_after, connect(server), b"", 0.1, 10) for _ in range(2)]
        results = [f.result() for f in trickling + idle]
    assert_served(background)
    print(f"cut off after {min(t for t, _ in results):.2f}-{max(t for t, _ in results):.2f} s")
    for seconds, answer in results:
        assert HEADER_S - 0.1 <= seconds <= HEADER_S + SLACK_S
        assert answer == b""  # closed without an answer (the request never began)


def test_trickled_body_gets_408_then_is_cut_off(server):
    head = (
        b"POST /v1/render HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: 100000\r\n\r\n"
    )
    with others(server) as background, ThreadPoolExecutor(4) as pool:
        socks = [connect(server) for _ in range(4)]
        for sock in socks:
            sock.sendall(head)
        results = [
            f.result() for f in [pool.submit(closed_after, s, b'{"mesh": "cube"   ', 0.1, 10) for s in socks]
        ]
    assert_served(background)
    print(f"cut off after {min(t for t, _ in results):.2f}-{max(t for t, _ in results):.2f} s")
    for seconds, answer in results:
        assert BODY_S - 0.1 <= seconds <= BODY_S + SLACK_S
        assert answer.startswith(b"HTTP/1.1 408 ")
        assert b"connection: close" in answer.lower() and b"did not arrive within 1.5 s" in answer


def counters(server: Server) -> tuple[float, float]:
    with server.client() as client:
        text = client.get("/metrics").text
    body = re.search(r"^facet_http_body_bytes_total ([0-9.e+]+)$", text, re.M)
    read = re.search(r"^facet_http_bytes_read_total ([0-9.e+]+)$", text, re.M)
    assert body and read
    return float(body.group(1)), float(read.group(1))


def test_chunked_upload_over_the_limit_is_stopped(server):
    body_before, read_before = counters(server)
    sock = connect(server)
    sock.sendall(
        b"POST /v1/render HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Transfer-Encoding: chunked\r\n\r\n"
    )
    chunk, sent = b"x" * 16384, 0
    sock.settimeout(5)
    try:
        while sent < 20 * LIMIT:  # 5 MiB offered, as fast as the socket takes it
            sock.sendall(b"%x\r\n" % len(chunk) + chunk + b"\r\n")
            sent += len(chunk)
    except OSError:
        pass  # the server closed the connection
    answer = read_all(sock)
    sock.close()
    time.sleep(0.2)
    body_after, read_after = counters(server)
    body, read = body_after - body_before, read_after - read_before
    print(f"\noffered {sent} bytes; the app received {body:.0f}, the server read {read:.0f} (limit {LIMIT})")
    assert sent > LIMIT + 64 * 1024
    assert answer == b"" or answer.startswith(b"HTTP/1.1 413 ")
    assert LIMIT < body <= LIMIT + 64 * 1024
    assert read <= LIMIT + 64 * 1024 + 2048  # + the request heads (this one and the /metrics GET)
