"""The hostile-input corpus (tests/hostile/, see make_corpus.py and expected.json) replayed through
``app.meshes.load_mesh`` and through ``POST /v1/render``.

Loader: every file in a fresh, warmed-up process (tests/hostile/replay.py) under the sandbox's audit
hook. Each must be refused with its expected status and reason, opening nothing but its own file and
connecting nowhere, within bounds that hold on any machine because they are measured against a
calibration taken in the same process (see ``cpu_budget_s`` and ``rss_budget_mib``): CPU time
against reading the file and loading a small legal file of its format, peak resident memory (the
kernel's high-water mark, reset per file, so numpy and C allocations count) against the file's
size, and wall time only as a hang guard.

HTTP: the same files as multipart uploads to a real server: the expected 4xx, every worker alive
afterwards, nothing blocked by the sandbox inside the workers."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.hostile import make_corpus, replay
from tests.server import ROOT, Server

HERE = Path(__file__).resolve().parents[1] / "hostile"
EXPECTED: dict[str, dict] = json.loads((HERE / "expected.json").read_text())
# CPU: a refusal may cost READ_PASSES reads of the file into fresh memory (the read itself, a copy,
# counting passes such as bytes.count: work at memory speed) plus SAMPLE_LOADS loads of the small
# legal sample of its format (the fixed costs: imports done, a header parsed, an error built). What
# it must not do is walk the file byte by byte in Python: one multiline regex over the 20 MB OBJ face
# line (app/mesh/references.py's mtllib scan, as it was) costs 9-14 reads. Measured on a 2-core
# EPYC VM, idle, with a CPU hog on one core and with the machine loaded to 8 (11 runs): the worst
# refusal, glb_flat_instances_1e6.glb (a read, a copy of its JSON chunk, two counts), used 0.45-0.73
# of its budget, the small files at most 0.34; that OBJ line through the whole-file regex 1.34-2.66
# (it fails, as it should), through a one-pass bytes.find scan 15-23 ms of ~70 ms (0.2-0.3).
READ_PASSES = 5
SAMPLE_LOADS = 10
# Memory: the file's bytes, one copy of them (a sliced chunk, a decode) and 16 MiB of working set.
# glb_flat_instances_1e6.glb peaks at 34.0 MiB of its 50.1 MiB budget (2 x 17.06 + 16), the small
# files under 0.2 MiB of 16.
COPIES, WORKING_SET_MIB = 2, 16.0
# Wall: a hang guard only (waiting on a pipe, a lock, a device file), so it bounds the time spent not
# running, wall - CPU: a shared 2-core machine deschedules a loaded process, but not for seconds.
HANG_S = 2.0
# Over HTTP a refusal's wall time also carries the upload through the client, the API process
# (multipart, sha256) and the worker's pipe: a few memory-speed passes per MiB. Measured here 0.018
# s/MiB idle (the 20 MB files in 0.26-0.35 s) and 0.13 s/MiB with the machine loaded (2.5 s); a hang
# guard of HANG_S + UPLOAD_S_PER_MIB x size allows 4x that worst case.
UPLOAD_S_PER_MIB = 0.5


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


def cpu_budget_s(result: dict) -> float:
    return READ_PASSES * result["read_cpu_s"] + SAMPLE_LOADS * result["reference_cpu_s"]


def rss_budget_mib(result: dict) -> float:
    return COPIES * result["size_mib"] + WORKING_SET_MIB


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_loader_refuses_in_bounded_time_and_memory(replayed, name):
    result, expected = replayed[name], EXPECTED[name]
    assert (result["status"], expected["reason"] in result["message"]) == (expected["status"], True), result
    assert result["cpu_s"] < cpu_budget_s(result), result
    assert result["wall_s"] - result["first_cpu_s"] < HANG_S, result
    assert result["extra_rss_mib"] is not None and result["extra_rss_mib"] < rss_budget_mib(result), result
    assert result["violations"] == []


def test_the_cpu_budget_refuses_a_whole_file_scan(files, replayed):
    # the bound can fail: one multiline regex over the 20 MB OBJ face line (what a loader that
    # walks the whole file does at the least) is over the budget of that file's refusal
    name = "obj_face_line_1e7.obj"
    data = files[name].read_bytes()
    scan_s = replay.least_cpu_s(lambda: sum(1 for _ in re.finditer(rb"(?m)^[ \t]*mtllib[ \t]+", data)), 3)
    assert scan_s > cpu_budget_s(replayed[name])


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
            if elapsed > HANG_S + UPLOAD_S_PER_MIB * files[name].stat().st_size / 2**20:
                slow.append((name, elapsed))
        metrics = client.get("/metrics").text
    assert slow == []
    assert [w["pid"] for w in server.workers()] == before
    assert "facet_worker_restarts_total{" not in metrics
    assert "facet_sandbox_blocked_total{" not in metrics
