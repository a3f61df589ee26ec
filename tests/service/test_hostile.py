"""The hostile-input corpus (tests/hostile/, see make_corpus.py and expected.json) replayed through
``app.meshes.load_mesh`` and through ``POST /v1/render``.

Loader: every file in a fresh, warmed-up process (tests/hostile/replay.py) under the sandbox's audit
hook. Each must be refused with its expected status and reason, using < 200 ms of CPU (wall time is
only checked against a hang bound: this machine is shared) and < 64 MiB of peak resident memory
above the process's level before it (the kernel's high-water mark, reset per file, so numpy and C
allocations count), opening nothing but its own file and connecting nowhere.

HTTP: the same files as multipart uploads to a real server: the expected 4xx, every worker alive
afterwards, nothing blocked by the sandbox inside the workers."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.hostile import make_corpus
from tests.server import ROOT, Server

HERE = Path(__file__).resolve().parents[1] / "hostile"
EXPECTED: dict[str, dict] = json.loads((HERE / "expected.json").read_text())
CPU_LIMIT_S = 0.2
WALL_LIMIT_S = 2.0  # a hang guard only
RSS_LIMIT_MIB = 64.0


def test_expected_json_matches_the_generator():
    assert EXPECTED == json.loads(json.dumps(make_corpus.expected()))
    for name, entry in EXPECTED.items():
        path = HERE / name
        if entry["generated"]:
            assert not path.exists()
        else:
            assert path.read_bytes() == make_corpus.CORPUS[name][0]
            assert path.stat().st_size < 64 * 1024
        assert 400 <= entry["status"] < 500


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    out = {name: HERE / name for name, entry in EXPECTED.items() if not entry["generated"]}
    folder = tmp_path_factory.mktemp("hostile")
    for name, data in make_corpus.generated().items():
        out[name] = folder / name
        out[name].write_bytes(data)
    return out


@pytest.fixture(scope="module")
def replayed(files) -> dict[str, dict]:
    command = [sys.executable, str(HERE / "replay.py"), *map(str, files.values())]
    run = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    results = [json.loads(line) for line in run.stdout.splitlines()]
    return {r["file"]: r for r in results}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_loader_refuses_in_bounded_time_and_memory(replayed, name):
    result, expected = replayed[name], EXPECTED[name]
    assert (result["status"], expected["reason"] in result["message"]) == (expected["status"], True), result
    assert result["cpu_s"] < CPU_LIMIT_S, result
    assert result["wall_s"] < WALL_LIMIT_S, result
    assert result["extra_rss_mib"] is not None and result["extra_rss_mib"] < RSS_LIMIT_MIB, result
    assert result["violations"] == []


def test_the_guard_sees_what_a_loader_would_open():
    # the audit hook the replay relies on: a read of /etc/passwd and a connection are refused and listed
    code = (
        "import socket; from app.mesh import sandbox\n"
        "with sandbox.guard() as g:\n"
        "    for f in (lambda: open('/etc/passwd'), lambda: socket.create_connection(('127.0.0.1', 9))):\n"
        "        try: f()\n"
        "        except PermissionError: pass\n"
        "print([e for e, _ in g.violations])\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert run.stdout.strip() == "['open', 'socket.getaddrinfo']", run.stderr


# ------------------------------------------------------------------------------------ over HTTP


@pytest.fixture(scope="module")
def server():
    with Server({"FACET_WORKERS": "1", "FACET_ACCESS_LOG": "false"}) as running:
        yield running


def test_http_refuses_every_file_and_no_worker_dies(server, files):
    before = [w["pid"] for w in server.workers()]
    slow: list[tuple[str, float]] = []
    with server.client() as client:
        for name in sorted(files):
            expected = EXPECTED[name]
            start = time.perf_counter()
            r = client.post("/v1/render", files={"mesh": (name, files[name].read_bytes())})
            elapsed = time.perf_counter() - start
            assert r.status_code == expected["status"], (name, r.text)
            body = r.json()
            assert body["field"] == "mesh" and expected["reason"] in body["message"], (name, body)
            if elapsed > WALL_LIMIT_S:
                slow.append((name, elapsed))
        metrics = client.get("/metrics").text
    assert slow == []
    assert [w["pid"] for w in server.workers()] == before
    assert "facet_worker_restarts_total{" not in metrics
    assert "facet_sandbox_blocked_total{" not in metrics
