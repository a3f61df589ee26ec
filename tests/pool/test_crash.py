"""Crash isolation: a render worker killed by SIGSEGV, SIGABRT and SIGKILL during a render, 20 times
each, on a real server with 2 workers and no retry (so the failing request itself is observed).

Each time: the request being rendered is found by its X-Request-Id in /readyz (the workers list the
request they are on), its worker is killed, and the request must be answered with a clean JSON 500
naming the signal within 1 s of the kill; the pool must be back to full capacity (both workers
alive, the killed one replaced) within 5 s. All the while a second client sends small renders:
every one succeeds, and no request of either client hangs (each has a 30 s timeout and none is hit).

On a loaded machine those seconds stretch, so each bound also grows with the machine's pace in the
same run: the median round trip of the second client's small renders (``pace_s``, 10-30 ms idle).
Answering a killed render is one such round trip's work (the supervisor sees the pipe close), a
replacement worker a few renders' (fork, GL context, warm-up): ANSWER_PACES and CAPACITY_PACES of
them, on top of the idle bounds. A lost answer or a restart loop takes 30 s, far past either.
"""

from __future__ import annotations

import os
import signal
import statistics
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import httpx
import pytest

from tests.server import Server

KILLS_PER_SIGNAL = 20
SIGNALS = (signal.SIGSEGV, signal.SIGABRT, signal.SIGKILL)
# long enough to be caught rendering (1024 point lights per pixel), short enough for 60 rounds
SLOW = {
    "mesh": "icosphere2",
    "scene": {
        "lights": [{"type": "point", "position": [0.01 * i, 2.0, 2.0]} for i in range(1024)],
        "output": {"width": 160, "height": 160, "samples": 1},
    },
}
FAST = {"width": 24, "height": 24, "samples": 1}
ANSWER_S, CAPACITY_S = 1.0, 5.0  # on an idle 2-core machine: 0.11 s and 1.6 s measured
# Measured with an image build and other suites beside it: answers within 0.87-1.09 s (past the
# fixed 1 s once), capacity within 2.6-3.7 s, at a pace of 50 ms: bounds of 2.0 s and 10 s then.
ANSWER_PACES, CAPACITY_PACES = 20, 100


@pytest.fixture(scope="module")
def server():
    env = {"FACET_WORKERS": "2", "FACET_RETRY_CRASHED": "false", "FACET_ACCESS_LOG": "false"}
    with Server(env) as running:
        yield running


def wait_for(condition: Any, timeout: float, step: float = 0.005) -> Any:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(step)
    return None


class Background:
    """Small renders in a loop on their own connection; records every (status, seconds).
    Also used by tests/test_slow_clients.py."""

    def __init__(self, server: Server, pause: float = 0.01):
        self.pause = pause
        self.client = server.client()
        self.results: list[tuple[int | str, float]] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self.stop.is_set():
            start = time.monotonic()
            try:
                status: int | str = self.client.get("/v1/render/cube", params=FAST, timeout=30).status_code
            except httpx.HTTPError as exc:
                status = type(exc).__name__
            self.results.append((status, time.monotonic() - start))
            time.sleep(self.pause)

    def __enter__(self) -> Background:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(60)
        self.client.close()


def kill_during_render(server: Server, client: httpx.Client, sig: int, n: int) -> dict[str, Any]:
    rid = f"crash-{sig}-{n}"
    answered: dict[str, Any] = {}

    def send() -> None:
        try:
            answered["response"] = client.post(
                "/v1/render", json=SLOW, headers={"X-Request-Id": rid}, timeout=30
            )
        except httpx.HTTPError as exc:
            answered["error"] = repr(exc)
        answered["at"] = time.monotonic()

    with ThreadPoolExecutor(1) as pool:
        pending = pool.submit(send)
        worker = wait_for(lambda: next((w for w in server.workers() if w["request_id"] == rid), None), 30)
        assert worker is not None, "the request never reached a worker"
        killed_at = time.monotonic()
        os.kill(worker["pid"], sig)
        pending.result(timeout=30)

    def full() -> bool:
        workers = server.workers()
        return all(w["state"] in ("idle", "busy") and w["pid"] not in (None, worker["pid"]) for w in workers)

    back = wait_for(full, 30, step=0.02)
    return {
        "answer_s": answered["at"] - killed_at,
        "capacity_s": time.monotonic() - killed_at if back else None,
        "response": answered.get("response"),
        "error": answered.get("error"),
    }


@pytest.mark.parametrize("sig", SIGNALS, ids=[s.name for s in SIGNALS])
def test_worker_killed_during_render(server, sig):
    rounds = []
    with server.client() as client, Background(server) as background:
        for n in range(KILLS_PER_SIGNAL):
            rounds.append(kill_during_render(server, client, sig, n))
    for r in rounds:
        assert r["error"] is None, r  # answered, not dropped or timed out
        response = r["response"]
        assert response.status_code == 500, response.text
        body = response.json()
        assert body["status"] == 500 and signal.Signals(sig).name in body["message"]
    answers = sorted(r["answer_s"] for r in rounds)
    capacity = sorted(r["capacity_s"] if r["capacity_s"] is not None else float("inf") for r in rounds)
    name = signal.Signals(sig).name
    pace_s = statistics.median(t for _, t in background.results)
    print(f"{name}: answered within {answers[-1]:.3f} s, full capacity within {capacity[-1]:.2f} s, "
          f"pace {pace_s * 1e3:.1f} ms")
    assert answers[-1] < ANSWER_S + ANSWER_PACES * pace_s
    assert capacity[-1] < CAPACITY_S + CAPACITY_PACES * pace_s
    statuses = [s for s, _ in background.results]
    assert len(statuses) >= KILLS_PER_SIGNAL
    assert set(statuses) == {200}, sorted(set(map(str, statuses)))
    assert max(t for _, t in background.results) < 30.0
