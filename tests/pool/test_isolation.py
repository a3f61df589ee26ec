"""Render workers hold no secret and take bounded memory (issue 19 item 3, app/pool/isolation.py).

On a real server started with a token and a cloud secret in its environment, for both start
methods: the worker's (and the fork server's) ``/proc/<pid>/environ`` holds neither, only the
allow-listed variables; the worker has no_new_privs and a finite RLIMIT_AS derived from the RSS
ceiling; the server still authenticates with its token and renders uploads (parsed in the confined
child, app/mesh/isolate.py). In a warm worker process under its own limits, an allocation far past
RLIMIT_AS fails with MemoryError at once (not at the RSS poll), a parse bomb is a 413, the guard
refuses a ctypes open of /etc/hostname, listing /etc and a loopback connection, and the worker
renders on."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import trimesh

from app.common.confine import LAYERS
from app.pool.isolation import MIN_HEADROOM, allowed_name, worker_env, worker_environment
from app.settings import MiB
from app.settings.service import Settings
from tests.server import ROOT, Server

TOKEN = "isolation-test-token-3f9c2a"
SECRET = "isolation-test-cloud-secret-77d1"
RSS_LIMIT_MB = 1500


@pytest.fixture(scope="module", params=["forkserver", "spawn"])
def server(request):
    env = {
        "FACET_WORKERS": "1", "FACET_ACCESS_LOG": "false", "FACET_API_TOKEN": TOKEN,
        "AWS_SECRET_ACCESS_KEY": SECRET, "FACET_WORKER_START_METHOD": request.param,
        "FACET_WORKER_RSS_LIMIT_MB": str(RSS_LIMIT_MB), "MESA_DEBUG": "silent",
    }
    with Server(env) as running:
        yield running


def environ_of(pid: int) -> dict[str, str]:
    raw = Path(f"/proc/{pid}/environ").read_bytes()
    pairs = [item.decode(errors="replace").partition("=") for item in raw.split(b"\0") if item]
    return {name: value for name, _, value in pairs}


def status_field(pid: int, name: str) -> str:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(name + ":"):
            return line.split(":", 1)[1].strip()
    raise AssertionError(f"{name} not in /proc/{pid}/status")


def address_space_limit(pid: int) -> int:
    for line in Path(f"/proc/{pid}/limits").read_text().splitlines():
        if line.startswith("Max address space"):
            return int(line.split()[3])  # the soft limit, bytes ("unlimited" fails here)
    raise AssertionError("no address-space line")


def test_the_worker_environment_holds_no_token_and_no_secret(server):
    pid = server.workers()[0]["pid"]
    raw = Path(f"/proc/{pid}/environ").read_bytes()
    assert TOKEN.encode() not in raw and SECRET.encode() not in raw
    env = environ_of(pid)
    assert "FACET_API_TOKEN" not in env and "AWS_SECRET_ACCESS_KEY" not in env
    assert env.get("MESA_DEBUG") == "silent" and "PATH" in env  # the allow-list reaches it
    assert all(allowed_name(name) or name.startswith("FACET_") for name in env), sorted(env)
    parent = int(status_field(pid, "PPid"))
    if parent != server.proc.pid:  # the fork server it came from: started clean too
        assert TOKEN.encode() not in Path(f"/proc/{parent}/environ").read_bytes()
    assert TOKEN.encode() in Path(f"/proc/{server.proc.pid}/environ").read_bytes()  # the API's own


def test_the_worker_has_no_new_privs_and_a_bounded_address_space(server):
    pid = server.workers()[0]["pid"]
    assert status_field(pid, "NoNewPrivs") == "1"
    limit = address_space_limit(pid)
    # Not a timing: the limit the worker set from its settings. RLIMIT_AS = the RSS ceiling + 2x the
    # warm worker's virtual excess, at least MIN_HEADROOM (app/pool/isolation.py); the excess of a
    # warm llvmpipe worker is 650-900 MB here, so the headroom is 1.3-1.8 GiB: 4 GiB bounds it above
    # with a 2x margin, and a limit that were not set (unlimited) fails.
    assert RSS_LIMIT_MB * MiB + MIN_HEADROOM <= limit <= RSS_LIMIT_MB * MiB + 4096 * MiB


def test_the_server_still_authenticates_and_renders_uploads(server):
    data = trimesh.creation.icosphere(2).export(file_type="stl")
    with server.client(auth=False) as anonymous:
        assert anonymous.get("/v1/meshes").status_code == 401
    with server.client() as client:
        r = client.post("/v1/render", files={"mesh": ("ball.stl", data)},
                        data={"scene": json.dumps({"output": {"width": 32, "height": 32, "samples": 1}})})
        assert r.status_code == 200, r.text
        metrics = client.get("/metrics").text
        confinement = client.get("/readyz").json()["parser_confinement"]
    assert "facet_sandbox_blocked_total{" not in metrics
    for layer in LAYERS:  # each layer: applied, or missing with a reason
        applied = layer in confinement["applied"]
        assert applied or confinement["missing"][layer]
        assert f'facet_parser_confinement{{layer="{layer}"}} {1.0 if applied else 0.0}' in metrics


def test_worker_environment_swaps_os_environ_for_the_block_only(monkeypatch):
    monkeypatch.setenv("FACET_API_TOKEN", TOKEN)
    monkeypatch.setenv("LC_ALL", "C.UTF-8")
    before = dict(os.environ)
    settings = Settings(gl_backend="osmesa")
    with worker_environment(settings):
        inside = dict(os.environ)
    assert dict(os.environ) == before
    assert "FACET_API_TOKEN" not in inside and inside["LC_ALL"] == "C.UTF-8"
    assert inside["FACET_GL_BACKEND"] == "osmesa"  # the worker's GL settings, written out
    assert worker_env(settings, {"FACET_API_TOKEN": "x", "PATH": "/bin"}) == {
        "PATH": "/bin", **{k: v for k, v in inside.items() if k.startswith("FACET_")}}


BOMB = textwrap.dedent("""
    import json, os, resource, socket, time
    from app.mesh import load_builtin
    from app.mesh.isolate import ParseFailed, run_isolated
    from app.pipeline import render_png
    from app.pool.child import RenderWorker, WorkerConfig
    from app.pool.isolation import limit_worker
    from app.scene import Scene
    from app.settings.service import Settings
    from tests.mesh.test_sandbox_isolation import _attempt, _libc_open, reporting

    config = WorkerConfig.from_settings(Settings(worker_rss_limit_mb=%d))
    worker = RenderWorker(config)
    bound = limit_worker(config.rss_limit_mb)
    found = {"bound": bound}
    cpu = time.process_time()
    try:
        bytearray(4 * bound)
    except MemoryError:
        found["worker_memory_error_cpu_s"] = time.process_time() - cpu

    def parse_bomb():
        return bytearray(4 * bound)

    try:
        run_isolated(parse_bomb)
    except ParseFailed as exc:
        found["parse"] = [exc.status, exc.message]
    mesh, parse = run_isolated(reporting(lambda: {
        "hostname": _libc_open(b"/etc/hostname"), "listdir": _attempt(lambda: os.listdir("/etc")),
        "connect": _attempt(lambda: socket.create_connection(("127.0.0.1", 9), timeout=1)),
    }))
    found["guarded"], found["applied"] = json.loads(mesh.name), parse.applied
    found["renders_after"] = len(render_png(worker.renderer, Scene(), load_builtin("cube"), 1).png) > 0
    print("RESULT " + json.dumps(found))
""")


def test_in_a_warm_worker_a_bomb_fails_at_once_and_the_guard_holds():
    script = BOMB % RSS_LIMIT_MB
    run = subprocess.run(
        [sys.executable, "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=120,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    line = next((x for x in run.stdout.splitlines() if x.startswith("RESULT ")), None)
    assert line is not None, run.stderr[-3000:]
    found = json.loads(line.removeprefix("RESULT "))
    assert found["bound"] >= RSS_LIMIT_MB * MiB + MIN_HEADROOM
    # one refused mmap: no page is touched, so no CPU to speak of (the RSS poll would be 100 ms away)
    assert found["worker_memory_error_cpu_s"] < 0.02
    assert found["parse"] == [413, "the mesh needs more memory than a worker may use"]
    assert found["renders_after"] is True
    guarded = found["guarded"]  # inside a warm worker (GL context up, limits set), under the guard:
    assert guarded["listdir"].startswith("refused") and guarded["connect"].startswith("refused")
    if "landlock" in found["applied"]:
        assert guarded["hostname"] == {"fd": -1, "errno": errno.EACCES}
