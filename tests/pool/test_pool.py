"""The render pool: crash recovery, deadlines, the memory ceiling, recycling, the bounded queue,
the worker mesh cache and graceful shutdown. Over HTTP (a real server, 1 worker, queue of 1)
where the acceptance asks for it, and on RenderPool directly for the supervisor's other paths.

"Slow" scenes are slow by construction (1024 point lights evaluated per pixel on llvmpipe), never
by a test hook in the server; tests wait on the worker's state, never on a duration."""

from __future__ import annotations

import asyncio
import hashlib
import os
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import pytest
import trimesh

from app.common.errors import FacetError
from app.common.lru import ByteLRU
from app.image.png import decode_png
from app.mesh import load_builtin
from app.pool import Image, MeshRef, RenderPool, RenderWork, Reply
from app.scene import Scene
from app.settings.service import Settings
from tests.server import Server


def many_lights(size: int) -> dict[str, Any]:
    lights = [{"type": "point", "position": [0.01 * i, 2.0, 2.0]} for i in range(1024)]
    return {"lights": lights, "output": {"width": size, "height": size, "samples": 1}}


SLOW = many_lights(384)  # ~0.8 s on 2 idle llvmpipe cores
FAST = {"output": {"width": 32, "height": 32, "samples": 1}}
UNTIMED_S = 600  # a deadline or grace period where a test is not about time (the client waits 120 s)


def wait_for(condition, timeout: float = 60.0, what: str = "condition") -> Any:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


# --------------------------------------------------------------------------------- over HTTP


@pytest.fixture(scope="module")
def server():
    # these tests are about outcomes, not time: the job deadline and the shutdown's grace are set
    # far past the slow render's work (SLOW, ~0.8 s idle), which a loaded 2-core machine stretched
    # past the default 30 s deadline (a 504 in a graceful-shutdown run at a load average of 16)
    env = {"FACET_WORKERS": "1", "FACET_QUEUE_SIZE": "1", "FACET_JOB_DEADLINE_S": str(UNTIMED_S),
           "FACET_SHUTDOWN_TIMEOUT_S": str(UNTIMED_S)}
    with Server(env) as running:
        yield running


def test_sigkill_during_render_then_next_request_succeeds(server):
    with server.client() as client, ThreadPoolExecutor(1) as pool:
        pending = pool.submit(client.post, "/v1/render", json={"mesh": "teapot", "scene": SLOW})
        busy = wait_for(
            lambda: next((w for w in server.workers() if w["state"] == "busy"), None), what="busy"
        )
        os.kill(busy["pid"], signal.SIGKILL)
        r = pending.result(timeout=120)
        if r.status_code == 200:  # the transparent retry on a fresh worker
            assert r.headers["x-retried"] == "1"
            assert decode_png(r.content).shape == (384, 384, 3)
        else:
            assert 500 <= r.status_code < 600
            assert "SIGKILL" in r.json()["message"]
        after = client.get("/v1/render/cube", params=FAST["output"])
        assert after.status_code == 200
        assert all(w["pid"] != busy["pid"] for w in server.workers())
        assert 'facet_worker_restarts_total{reason="crash"} 1.0' in client.get("/metrics").text


def test_full_queue_gives_503_with_retry_after(server):
    with server.client() as client, ThreadPoolExecutor(4) as pool:
        body = {"mesh": "cube", "scene": many_lights(256)}  # long enough for 3 more requests to arrive
        futures = [pool.submit(client.post, "/v1/render", json=body)]
        wait_for(lambda: any(w["state"] == "busy" for w in server.workers()), what="busy")
        futures += [pool.submit(client.post, "/v1/render", json=body) for _ in range(3)]
        responses = [f.result(timeout=120) for f in futures]
    statuses = sorted(r.status_code for r in responses)
    assert statuses == [200, 200, 503, 503]  # 1 rendering + 1 queued; the rest refused at once
    for r in responses:
        if r.status_code == 503:
            assert r.headers["retry-after"] == "1"
            assert "queue is full" in r.json()["message"]


def test_many_output_sizes_on_one_worker_all_render(server):
    # a worker keeps render targets per (size, samples); past its cache's bound every size must still
    # render (an unexpected worker exception replaces the worker and retries the job once)
    with server.client() as client:
        for i in range(12):
            params = {"width": 20 + i, "height": 16, "samples": 1 + i % 2}
            r = client.get("/v1/render/cube", params=params)
            assert r.status_code == 200, r.text
            assert decode_png(r.content).shape == (16, 20 + i, 3)


def test_graceful_shutdown_finishes_the_job_in_flight(server):
    with server.client() as client, ThreadPoolExecutor(1) as pool:
        pending = pool.submit(client.post, "/v1/render", json={"mesh": "cube", "scene": SLOW})
        wait_for(lambda: any(w["state"] == "busy" for w in server.workers()), what="busy")
        stopper = threading.Thread(target=server.stop, args=(UNTIMED_S,))
        stopper.start()
        r = pending.result(timeout=600)
        stopper.join(600)
    assert r.status_code == 200
    assert server.proc is not None and server.proc.returncode in (0, -signal.SIGTERM)  # uvicorn re-raises it
    assert "Application shutdown complete" in server.log()


# ------------------------------------------------------------------------------ RenderPool itself


def submit(pool: RenderPool, scene: dict[str, Any], mesh: MeshRef, data: bytes | None = None) -> Reply:
    reply = asyncio.run(pool.submit(RenderWork(Scene.model_validate(scene)), mesh, data))
    assert isinstance(reply.outcome, Image)  # a failure raises FacetError
    return reply


def builtin(name: str) -> MeshRef:
    return MeshRef(load_builtin(name).content_hash, "builtin", name)


def started(settings: Settings) -> RenderPool:
    pool = RenderPool(settings)
    pool.start()
    wait_for(lambda: pool.status()["ready"], what="pool ready")
    return pool


@pytest.fixture(scope="module")
def pool():
    settings = Settings(
        workers=1,
        job_deadline_s=1.5,
        worker_max_renders=4,
        retry_crashed=False,
        worker_mesh_cache_bytes=60_000,
    )
    running = started(settings)
    yield running
    running.close()


def worker(pool: RenderPool) -> dict[str, Any]:
    return pool.status()["workers"][0]


def test_crash_without_retry_is_a_clean_500(pool):
    result: dict[str, Any] = {}
    thread = threading.Thread(target=lambda: result.update(error=_error(pool, SLOW)))
    thread.start()
    busy = wait_for(lambda: worker(pool)["state"] == "busy" and worker(pool), what="busy")
    os.kill(busy["pid"], signal.SIGKILL)
    thread.join(60)
    assert result["error"].status == 500
    assert "SIGKILL" in result["error"].message
    assert submit(pool, FAST, builtin("cube")).outcome.png


def _error(pool: RenderPool, scene: dict[str, Any]) -> FacetError:
    try:
        submit(pool, scene, builtin("cube"))
    except FacetError as exc:
        return exc
    raise AssertionError("the job did not fail")


def test_deadline_overrun_kills_and_replaces_the_worker(pool):
    before = wait_for(lambda: worker(pool)["state"] == "idle" and worker(pool), what="idle")
    error = _error(pool, many_lights(1024))  # ~6 s of work against a 1.5 s deadline
    assert error.status == 504
    assert "deadline" in error.message
    assert worker(pool)["pid"] != before["pid"]
    assert submit(pool, FAST, builtin("cube")).outcome.png


def test_recycled_after_k_renders(pool):
    first = wait_for(lambda: worker(pool)["state"] == "idle" and worker(pool), what="idle")
    for _ in range(4 - first["renders"]):
        submit(pool, FAST, builtin("icosphere1"))
    wait_for(lambda: worker(pool)["pid"] not in (None, first["pid"]), what="a recycled worker")
    assert worker(pool)["renders"] == 0


def _stl(scale: float) -> tuple[MeshRef, bytes]:
    mesh = trimesh.creation.icosphere(subdivisions=3)
    mesh.apply_scale(scale)
    data = mesh.export(file_type="stl")
    return MeshRef(hashlib.sha256(data).hexdigest(), "upload", "ball", "stl"), data


def test_worker_mesh_cache_and_resend_after_eviction(pool):
    (a, a_data), (b, b_data) = _stl(1.0), _stl(2.0)  # ~46 kB parsed each; the worker LRU holds 60 kB
    wait_for(lambda: worker(pool)["state"] == "idle" and worker(pool)["renders"] == 0, what="fresh worker")
    assert submit(pool, FAST, a, a_data).mesh_cached is False
    again = submit(pool, FAST, a, a_data)
    assert again.mesh_cached is True and again.gpu_cached is True
    assert submit(pool, FAST, b, b_data).mesh_cached is False  # evicts a
    resent = submit(pool, FAST, a, a_data)
    assert resent.mesh_cached is False and resent.mesh_resent is True


def test_rss_ceiling_replaces_the_worker(pool):
    baseline = wait_for(lambda: worker(pool)["rss_mb"], what="rss")  # a fresh-ish worker's resident memory
    # A budget from the work, not the machine: a fresh worker of the same build starts within a few
    # MB of the baseline, the float32 2048² render below adds ~100 MB (a 64 MiB target, its read-back
    # and the image): the 40 MB ceiling lies between, 2.5x under the growth. Nothing here is timed
    # (wait_for's 60 s is a hang guard).
    bloated = started(Settings(workers=1, worker_rss_limit_mb=baseline + 40, retry_crashed=False))
    try:
        first = worker(bloated)["pid"]
        # ~+100 MB of frame buffers: a float32 target (auto would draw 8-bit: a quarter of it)
        big = {"output": {"width": 2048, "height": 2048, "samples": 1, "precision": "float32"}}
        try:
            submit(bloated, big, builtin("cube"))  # finished before a check saw the growth: recycled after
        except FacetError as exc:  # or killed during the render
            assert exc.status == 500 and "memory ceiling" in exc.message
        wait_for(lambda: bloated.metrics.restarts.labels("rss")._value.get() >= 1, what="an rss restart")
        wait_for(lambda: worker(bloated)["pid"] not in (None, first), what="a new worker")
    finally:
        bloated.close()


def test_close_finishes_jobs_in_flight_and_refuses_new_ones():
    pool = started(Settings(workers=1, job_deadline_s=UNTIMED_S, shutdown_timeout_s=UNTIMED_S))
    results: list[Any] = []
    thread = threading.Thread(target=lambda: results.append(submit(pool, many_lights(256), builtin("cube"))))
    thread.start()
    wait_for(lambda: worker(pool)["state"] == "busy", what="busy")
    pool.close()
    thread.join(60)
    assert results and isinstance(results[0].outcome, Image)
    with pytest.raises(FacetError) as refused:
        submit(pool, FAST, builtin("cube"))
    assert refused.value.status == 503
    assert worker(pool)["pid"] is None


def test_byte_lru():
    lru: ByteLRU[str] = ByteLRU(10)
    assert lru.put("a", "A", 4) and lru.put("b", "B", 4)
    assert lru.get("a") == "A"  # a is now the most recent
    lru.put("c", "C", 4)
    assert "b" not in lru and "a" in lru and "c" in lru
    assert lru.total == 8
    assert not lru.put("huge", "H", 11)
    assert "huge" not in lru and len(lru) == 2
