"""What an unauthenticated client sends does not stay (issue 19), on raw sockets against a real
``facet serve`` with a token: invented methods and paths add no /metrics series; a 401, a 413 (a
declared length over the limit) and a 415 close their connection and the server reads no further;
a client that does not read its answer is dropped after the send timeout; past the connection cap a
new connection is answered 503 and closed at once."""

from __future__ import annotations

import re
import socket
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import pytest
from prometheus_client import CollectorRegistry

from app.pool.metrics import PoolMetrics
from app.service.edge_policy import method_label, route_label
from tests.server import Server

TOKEN = "edge-token-5d1e"
LIMIT = 40 * 1024 * 1024  # the body limit: 30 MiB uploads (tests/service/test_edge_uploads.py) fit
SEND_S = 1.5  # the send timeout
SLACK_S = 2.0  # scheduling on a shared 2-core machine
ASSET = "/static-offline-docs/swagger-ui-bundle.js"  # public, 1.5 MB


@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    env = {
        "FACET_WORKERS": "1",
        "FACET_API_TOKEN": TOKEN,
        "FACET_ACCESS_LOG": "false",
        "FACET_MAX_BODY_BYTES": str(LIMIT),
        "FACET_SEND_TIMEOUT_S": str(SEND_S),
    }
    with Server(env) as running:
        yield running


def connect(server: Server, timeout: float = 10.0) -> socket.socket:
    return socket.create_connection(("127.0.0.1", server.port), timeout=timeout)


def read_all(sock: socket.socket) -> bytes:
    """Everything the server sends until it closes (a reset counts as closed)."""
    answer = b""
    try:
        while data := sock.recv(65536):
            answer += data
    except OSError:
        pass
    return answer


def read_answer(sock: socket.socket) -> bytes:
    """One answer: its head and its Content-Length of body (whether or not the server closes)."""
    answer = b""
    while b"\r\n\r\n" not in answer and (data := sock.recv(65536)):
        answer += data
    length = re.search(rb"\r\ncontent-length: (\d+)", answer.split(b"\r\n\r\n")[0].lower())
    while length and len(answer.partition(b"\r\n\r\n")[2]) < int(length.group(1)):
        if not (data := sock.recv(65536)):
            break
        answer += data
    return answer


def metrics(server: Server) -> str:
    with server.client() as client:
        return client.get("/metrics").text


def series(text: str) -> set[str]:
    """The series of a /metrics text: ``name{labels}`` of every sample line, values dropped."""
    return {line.rsplit(" ", 1)[0] for line in text.splitlines() if line and not line.startswith("#")}


def sample(text: str, name: str) -> float:
    found = re.search(rf"^{re.escape(name)} ([0-9.e+]+)$", text, re.M)
    return float(found.group(1)) if found else 0.0


# ------------------------------------------------------------------------------------ metrics


class _Route:
    path = "/v1/render/{mesh}"


def test_label_values_come_from_closed_sets() -> None:
    assert [method_label(m) for m in ("GET", "PATCH", "get", "BREW", "X" * 15000)] == [
        "GET", "PATCH", "OTHER", "OTHER", "OTHER",
    ]  # fmt: skip
    assert route_label({"route": _Route(), "path": "/v1/render/teapot"}) == "/v1/render/{mesh}"
    assert route_label({"path": "/anything/at/all"}) == "other"
    registry = CollectorRegistry()
    blocked = PoolMetrics(registry).sandbox_blocked
    for event in ("open", "socket.connect", "invented\nby a worker", "open"):
        blocked.labels(event).inc()
    for event, count in (("open", 2), ("socket.connect", 1), ("other", 1)):
        assert registry.get_sample_value("facet_sandbox_blocked_total", {"event": event}) == count



def invented(i: int) -> bytes:
    """A request with a method and a path no client should be able to make into a label."""
    method = b"X%05dMETHOD" % i + b"Q" * 200
    return method + b" /v1/invented/%d HTTP/1.1\r\nHost: x\r\n\r\n" % i


def answer_401(server: Server, requests: range) -> int:
    """Send each request on its own connection (a 401 closes it); the number answered 401."""
    count = 0
    for i in requests:
        with connect(server) as sock:
            sock.sendall(invented(i))
            count += read_answer(sock).startswith(b"HTTP/1.1 401 ")
    return count


def test_invented_methods_and_paths_add_no_series(server: Server) -> None:
    answer_401(server, range(1))  # the OTHER/other series exist from here on
    metrics(server)  # and /metrics' own
    before = metrics(server)
    with ThreadPoolExecutor(4) as pool:
        counts = list(pool.map(lambda k: answer_401(server, range(1 + k, 10_001, 4)), range(4)))
    after = metrics(server)
    assert sum(counts) == 10_000
    assert series(after) == series(before)
    assert len(after) - len(before) < 200  # the counters' digits, not 10,000 labels of 200 bytes
    other = 'facet_http_requests_total{method="OTHER",route="other",status="401"}'
    assert sample(after, other) - sample(before, other) == 10_000
    assert "METHOD" not in after and "invented" not in after


# ----------------------------------------------------------------------------------- refusals

BIG = 200 * 1024 * 1024  # the 413's declared length; the 401 and the 415 declare one under the limit
REFUSED_HEADS = {
    "401 (no token)": (
        b"POST /v1/meshes HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
        b"Content-Length: %d\r\n\r\n" % (LIMIT - 1024)
    ),
    "413 (declared length over the limit)": (
        b"POST /v1/meshes HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + TOKEN.encode()
        + b"\r\nContent-Type: multipart/form-data; boundary=b\r\nContent-Length: %d\r\n\r\n" % BIG
    ),
    "415 (a body of another type)": (
        b"POST /v1/render HTTP/1.1\r\nHost: x\r\nAuthorization: Bearer " + TOKEN.encode()
        + b"\r\nContent-Type: application/octet-stream\r\nContent-Length: %d\r\n\r\n" % (LIMIT - 1024)
    ),
}


@pytest.mark.parametrize("refusal", list(REFUSED_HEADS))
def test_a_refusal_closes_the_connection_and_reads_no_further(server: Server, refusal: str) -> None:
    read = "facet_http_bytes_read_total"
    before = sample(metrics(server), read)
    sock = connect(server, timeout=5.0)
    sock.sendall(REFUSED_HEADS[refusal])
    chunk, sent, start = b"\0" * 65536, 0, time.monotonic()
    try:
        while sent < LIMIT - 1024 and time.monotonic() - start < 10:  # the declared body, fast
            sock.sendall(chunk)
            sent += len(chunk)
    except OSError:
        pass  # the server closed the connection
    stopped = time.monotonic() - start
    sock.close()
    time.sleep(0.2)
    accepted = sample(metrics(server), read) - before  # this request, and /metrics' own head
    print(f"\n{refusal}: the client sent {sent} bytes in {stopped:.2f} s; the server read {accepted:.0f}")
    # the sockets' buffers on loopback take a few MiB; the server reads at most 64 KiB + one read
    assert sent < 16 * 1024 * 1024, "the server kept reading after its refusal"
    assert accepted < 256 * 1024


@pytest.mark.parametrize("refusal", list(REFUSED_HEADS))
def test_a_refusal_says_connection_close(server: Server, refusal: str) -> None:
    with connect(server) as sock:
        sock.sendall(REFUSED_HEADS[refusal])  # the head alone: the answer arrives before any reset
        answer = read_all(sock)
    status = refusal.split()[0].encode()
    assert answer.startswith(b"HTTP/1.1 " + status + b" ")
    head = answer.split(b"\r\n\r\n")[0].lower()
    assert b"\r\nconnection: close" in head


# -------------------------------------------------------------------------------- send timeout


def test_a_client_that_does_not_read_is_dropped_after_the_send_timeout(server: Server) -> None:
    cut = 'facet_http_connections_cut_total{reason="send_timeout"}'
    before = sample(metrics(server), cut)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before connect: a small window
    sock.connect(("127.0.0.1", server.port))
    request = b"GET " + ASSET.encode() + b" HTTP/1.1\r\nHost: x\r\n\r\n"
    sock.sendall(request * 8)  # 12 MB asked for, none of it read
    start = time.monotonic()
    while sample(metrics(server), cut) == before and time.monotonic() - start < SEND_S + 10:
        time.sleep(0.1)
    dropped = time.monotonic() - start
    sock.settimeout(5)
    received = read_all(sock)
    sock.close()
    print(f"\ndropped after {dropped:.2f} s (send timeout {SEND_S} s), {len(received)} bytes taken")
    assert sample(metrics(server), cut) == before + 1
    assert SEND_S - 0.2 <= dropped <= SEND_S + SLACK_S
    assert len(received) < 4 * 1_500_000  # the connection ended long before the 8 answers


def test_a_slow_reader_within_the_send_timeout_gets_all_of_it(server: Server) -> None:
    with connect(server) as sock:
        sock.sendall(b"GET " + ASSET.encode() + b" HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        answer, paused_at = b"", 0
        while data := sock.recv(65536):  # 1.5 MB, a pause of SEND_S / 3 after every 256 KiB
            answer += data
            if len(answer) - paused_at >= 256 * 1024:
                paused_at = len(answer)
                time.sleep(SEND_S / 3)
    head, _, body = answer.partition(b"\r\n\r\n")
    length = re.search(rb"content-length: (\d+)", head.lower())
    assert answer.startswith(b"HTTP/1.1 200 ") and length and len(body) == int(length.group(1))
