"""Upload bodies are admitted against the budget of body bytes in flight and kept in memory (issue
19), against a real ``facet serve`` (no token, budget 64 MiB, body limit 40 MiB, cap of 12 open
connections, TMPDIR an empty folder of the test's): of 8 concurrent 30 MiB uploads, 2 are admitted
and 6 answered 503 with Retry-After before their bodies are read; a chunked body that would pass the
budget is refused mid-stream; the server's RSS grows by what the budget admits, not by 240 MiB; no
file is opened under its temporary directory. Past the connection cap, a new connection is answered
503 at once and closed. Without a token, renders are publicly cacheable and uploads listed."""

from __future__ import annotations

import os
import re
import socket
import tempfile
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import trimesh

from tests.server import Server
from tests.service.test_edge import connect, metrics, read_all, sample

MiB = 1024 * 1024
BUDGET, LIMIT, UPLOAD, CAP = 64 * MiB, 40 * MiB, 30 * MiB, 12
BOUNDARY = b"facetedge"


@pytest.fixture(scope="module")
def tmpdir_of_server() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="facet-edge-tmp-") as folder:
        yield Path(folder)


@pytest.fixture(scope="module")
def server(tmpdir_of_server: Path) -> Iterator[Server]:
    env = {
        "FACET_WORKERS": "1",
        "FACET_ACCESS_LOG": "false",
        "FACET_MAX_BODY_BYTES": str(LIMIT),
        "FACET_UPLOAD_BUDGET_BYTES": str(BUDGET),
        "FACET_MAX_CONNECTIONS": str(CAP),
        "TMPDIR": str(tmpdir_of_server),
    }
    with Server(env) as running:
        yield running


def multipart_upload(size: int) -> tuple[bytes, bytes]:
    """(head, body) of a POST /v1/meshes whose ``mesh`` part is ``size`` bytes (an STL that says it
    holds no triangles: refused by its precheck once it is all read)."""
    part = b"\0" * size
    body = (
        b"--" + BOUNDARY + b'\r\nContent-Disposition: form-data; name="mesh"; filename="big.stl"\r\n'
        b"Content-Type: application/octet-stream\r\n\r\n" + part + b"\r\n--" + BOUNDARY + b"--\r\n"
    )
    head = (
        b"POST /v1/meshes HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
        b"Content-Type: multipart/form-data; boundary="
        + BOUNDARY + b"\r\nContent-Length: %d\r\n\r\n" % len(body)
    )
    return head, body


def answered_at_once(sock: socket.socket, within: float) -> bytes:
    """What the server answered within ``within`` s (b"": nothing yet; the socket keeps its timeout)."""
    timeout = sock.gettimeout()
    sock.settimeout(within)
    try:
        return sock.recv(65536)
    except TimeoutError:
        return b""
    finally:
        sock.settimeout(timeout)


def kib(status_line: str, pid: int) -> int:
    text = Path(f"/proc/{pid}/status").read_text()
    found = re.search(rf"^{status_line}:\s+(\d+) kB$", text, re.M)
    assert found
    return int(found.group(1))


class FdWatch:
    """Polls the server's open files every 5 ms: any under its temporary directory is recorded."""

    def __init__(self, pid: int, folder: Path):
        self.pid, self.folder, self.seen = pid, str(folder.resolve()), set()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self.stop.is_set():
            for fd in os.listdir(f"/proc/{self.pid}/fd"):
                try:
                    target = os.readlink(f"/proc/{self.pid}/fd/{fd}")
                except OSError:
                    continue
                if target.startswith(self.folder):
                    self.seen.add(target)
            time.sleep(0.005)

    def __enter__(self) -> FdWatch:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(10)


def test_concurrent_uploads_stay_within_the_budget_in_memory(server: Server, tmpdir_of_server: Path) -> None:
    assert server.proc is not None
    pid, files_before = server.proc.pid, sorted(tmpdir_of_server.rglob("*"))
    rss_before = kib("VmRSS", pid)
    head, body = multipart_upload(UPLOAD)
    socks = [connect(server, timeout=60) for _ in range(8)]
    for sock in socks:
        sock.sendall(head)
    early = [answered_at_once(sock, 1.0) for sock in socks]
    refused = [answer for answer in early if answer]
    admitted = [sock for sock, answer in zip(socks, early, strict=True) if not answer]
    assert len(admitted) == BUDGET // (len(body)), [a[:40] for a in refused]
    for answer in refused:
        assert answer.startswith(b"HTTP/1.1 503 ") and b"\r\nretry-after: 1\r\n" in answer.lower()
        assert b"\r\nconnection: close\r\n" in answer.lower() and b'"field":"body"' in answer
    answers: list[bytes] = []
    with FdWatch(pid, tmpdir_of_server) as watch:
        senders = [threading.Thread(target=lambda s=s: (s.sendall(body), answers.append(read_all(s))))
                   for s in admitted]
        for thread in senders:
            thread.start()
        for thread in senders:
            thread.join(120)
    for sock in socks:
        sock.close()
    grown_mib = (kib("VmHWM", pid) - rss_before) / 1024
    text = metrics(server)
    print(f"\n{len(admitted)} admitted, {len(refused)} refused; peak RSS +{grown_mib:.0f} MiB; answers "
          f"{[a.split(b' ')[1] for a in answers]}")
    assert sorted(a.split(b" ")[1] for a in answers) == [b"422"] * len(admitted)  # all read, parsed
    assert UPLOAD * len(admitted) <= sample(text, "facet_body_bytes_in_flight_max") <= BUDGET
    assert sample(text, "facet_body_bytes_in_flight") == 0
    # a body in memory as the stream's chunks, the part, the bytes handed to the worker: about 3 copies
    # of what the budget admitted, and 32 MiB for the rest (unbounded, 8 uploads would take 720 MiB)
    assert grown_mib <= 3 * BUDGET / MiB + 32
    assert watch.seen == set(), "a part was spooled to a file under the temporary directory"
    assert sorted(tmpdir_of_server.rglob("*")) == files_before


def test_a_chunked_body_past_the_budget_is_refused_mid_stream(server: Server) -> None:
    refused_before = sample(metrics(server), "facet_body_budget_refused_total")
    holder_head, _ = multipart_upload(LIMIT - 2 * MiB)
    with connect(server) as holder, connect(server, timeout=10) as chunked:
        holder.sendall(holder_head)  # reserves 38 MiB of the 64 and sends nothing more
        time.sleep(0.3)
        chunked.sendall(
            b"POST /v1/meshes HTTP/1.1\r\nHost: x\r\nTransfer-Encoding: chunked\r\n"
            b"Content-Type: multipart/form-data; boundary=" + BOUNDARY + b"\r\n\r\n"
        )
        part_head = (
            b"--" + BOUNDARY + b'\r\nContent-Disposition: form-data; name="mesh"; filename="a.stl"\r\n\r\n'
        )
        chunked.sendall(b"%x\r\n" % len(part_head) + part_head + b"\r\n")
        chunk, sent = b"\0" * 65536, 0
        try:
            while sent < LIMIT - MiB:  # 39 MiB offered, 26 MiB admitted
                chunked.sendall(b"%x\r\n" % len(chunk) + chunk + b"\r\n")
                sent += len(chunk)
        except OSError:
            pass  # refused: the server closed the connection
        answer = read_all(chunked)
    print(f"\nthe chunked body was stopped after {sent} bytes offered")
    assert sample(metrics(server), "facet_body_budget_refused_total") == refused_before + 1
    assert sent < BUDGET - (LIMIT - 2 * MiB) + 8 * MiB  # what was left, and the sockets' buffers
    assert answer == b"" or answer.startswith(b"HTTP/1.1 503 ")  # a reset may overtake the answer


def test_past_the_connection_cap_a_connection_is_refused_at_once(server: Server) -> None:
    time.sleep(0.5)  # the connections of the tests before are gone
    held = []
    for _ in range(CAP):
        sock = connect(server)
        sock.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        assert sock.recv(65536).startswith(b"HTTP/1.1 200 ")  # open, kept alive
        held.append(sock)
    with connect(server) as over:
        answer = read_all(over)  # sent at accept, before any request
    assert answer.startswith(b"HTTP/1.1 503 ") and b"retry-after: 1\r\n" in answer.lower()
    assert b"connection: close\r\n" in answer.lower()
    held.pop().close()
    time.sleep(0.3)
    with connect(server) as again:
        again.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        assert read_all(again).startswith(b"HTTP/1.1 200 ")
    for sock in held:
        sock.close()
    assert sample(metrics(server), 'facet_http_connections_cut_total{reason="connection_cap"}') == 1


def test_without_a_token_renders_are_public_and_uploads_listed(server: Server) -> None:
    stl = trimesh.creation.box().export(file_type="stl")
    with server.client() as client:
        image = client.get("/v1/render/cube", params={"width": "32", "height": "24", "samples": "1"})
        uploaded = client.post("/v1/meshes", files={"mesh": ("box.stl", stl)}).json()
        listing = client.get("/v1/meshes").json()
    assert image.status_code == 200 and image.headers["cache-control"].startswith("public, max-age=")
    assert "authorization" not in image.headers.get("vary", "").lower()  # Vary: Accept only (negotiated)
    assert uploaded["hash"] in {item["hash"] for item in listing["uploaded"]}
