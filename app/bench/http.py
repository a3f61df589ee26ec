"""``facet bench http``: a bounded load test of the HTTP service against the in-process render time.

It starts its own ``facet serve`` on 127.0.0.1 on a free port (never another host), renders the same
scene with ``render_png`` in this process for the baseline, then sends ``GET /v1/render/<mesh>`` at
concurrency 1, 4 and 16: a fixed number of requests per level, cut short by a time budget. Reports
throughput and p50/p99 latency; writes http.json and http.csv.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from app.bench._common import add_common_args, format_table, frames_for, machine_info, write_results
from app.gpu import GLRenderer
from app.mesh import load_builtin
from app.pipeline import render_png
from app.scene import Scene


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    if not ordered:
        return float("nan")
    k = (len(ordered) - 1) * q
    lo, hi = int(k), min(int(k) + 1, len(ordered) - 1)
    return ordered[lo] + (ordered[hi] - ordered[lo]) * (k - lo)


def in_process(mesh_name: str, params: dict[str, Any], frames: int, backend: str | None) -> dict[str, Any]:
    renderer = GLRenderer(backend)
    scene = Scene.model_validate({"output": params})
    mesh = load_builtin(mesh_name)
    for _ in range(3):
        render_png(renderer, scene, mesh)
    times = []
    for _ in range(frames):
        start = time.perf_counter()
        render_png(renderer, scene, mesh)
        times.append(time.perf_counter() - start)
    machine = machine_info(renderer)
    renderer.release()
    return {
        "machine": machine,
        "median_ms": statistics.median(times) * 1e3,
        "p99_ms": _percentile(times, 0.99) * 1e3,
    }


class _Server:
    def __init__(self, workers: int, backend: str | None):
        self.port = _free_port()
        env = {k: v for k, v in os.environ.items() if k != "FACET_API_TOKEN"}
        env.update({"FACET_WORKERS": str(workers), "FACET_ACCESS_LOG": "false", "FACET_QUEUE_SIZE": "64"})
        if backend:
            env["FACET_GL_BACKEND"] = backend
        self.log = tempfile.TemporaryFile()
        command = [sys.executable, "-m", "app.cli", "serve", "--host", "127.0.0.1", "--port", str(self.port)]
        self.proc = subprocess.Popen(command, env=env, stdout=self.log, stderr=self.log)
        self.url = f"http://127.0.0.1:{self.port}"

    def wait_ready(self, timeout: float = 90.0) -> None:
        import httpx

        end = time.monotonic() + timeout
        while time.monotonic() < end and self.proc.poll() is None:
            try:
                if httpx.get(f"{self.url}/readyz", timeout=2.0).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        self.log.seek(0)
        raise RuntimeError(
            "the server did not become ready:\n" + self.log.read().decode(errors="replace")[-2000:]
        )

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(60)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()


async def _level(url: str, path: str, params: dict[str, Any], concurrency: int, count: int, budget: float):
    import httpx

    latencies: list[float] = []
    statuses: dict[int, int] = {}
    issued = 0
    limits = httpx.Limits(max_connections=concurrency, max_keepalive_connections=concurrency)
    async with httpx.AsyncClient(base_url=url, limits=limits, timeout=120.0) as client:
        await asyncio.gather(
            *(client.get(path, params=params) for _ in range(concurrency))
        )  # warm connections
        start = time.perf_counter()
        end = start + budget

        async def user() -> None:
            nonlocal issued
            while issued < count and time.perf_counter() < end:
                issued += 1
                t0 = time.perf_counter()
                response = await client.get(path, params=params)
                latencies.append(time.perf_counter() - t0)
                statuses[response.status_code] = statuses.get(response.status_code, 0) + 1

        await asyncio.gather(*(user() for _ in range(concurrency)))
        elapsed = time.perf_counter() - start
    ok = statuses.get(200, 0)
    return {
        "concurrency": concurrency,
        "requests": len(latencies),
        "ok": ok,
        "errors": len(latencies) - ok,
        "seconds": elapsed,
        "throughput": ok / elapsed if elapsed > 0 else float("nan"),
        "p50_ms": _percentile(latencies, 0.5) * 1e3,
        "p99_ms": _percentile(latencies, 0.99) * 1e3,
        "statuses": {str(k): v for k, v in sorted(statuses.items())},
    }


def run(args: argparse.Namespace) -> int:
    size = args.size or (64 if args.quick else 256)
    count = args.requests or (12 if args.quick else 200)
    budget = args.budget or (10.0 if args.quick else 30.0)
    workers = args.workers or (1 if args.quick else min(4, os.cpu_count() or 1))
    levels = [int(c) for c in args.concurrency.split(",")]
    params = {"width": size, "height": size}
    baseline = in_process(args.mesh, params, frames_for(args, 30, 5), args.backend)
    server = _Server(workers, args.backend)
    try:
        server.wait_ready()
        rows = [
            asyncio.run(_level(server.url, f"/v1/render/{args.mesh}", params, c, count, budget))
            for c in levels
        ]
    finally:
        server.stop()
    for row in rows:
        row["in_process_ms"] = baseline["median_ms"]
        row["p50_over_in_process"] = row["p50_ms"] / baseline["median_ms"]
    machine = baseline["machine"]
    print(
        f"facet bench http: GET /v1/render/{args.mesh} {size}x{size} (default scene), {workers} workers; "
        f"{machine['cores']} cores, {machine['cpu']}, {machine['gl_renderer']}"
    )
    print(f"in-process render_png: median {baseline['median_ms']:.1f} ms, p99 {baseline['p99_ms']:.1f} ms")
    columns = [
        ("concurrency", "concurrency", "d"),
        ("requests", "requests", "d"),
        ("errors", "errors", "d"),
        ("throughput", "req/s", ".1f"),
        ("p50_ms", "p50 ms", ".1f"),
        ("p99_ms", "p99 ms", ".1f"),
        ("in_process_ms", "in-process ms", ".1f"),
        ("p50_over_in_process", "p50/in-process", ".2f"),
    ]
    print(format_table(rows, columns))
    settings = {"mesh": args.mesh, "size": size, "workers": workers, "requests": count, "budget_s": budget}
    paths = write_results(Path(args.out), "http", machine, settings, rows, in_process=baseline)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0 if all(r["errors"] == 0 for r in rows) else 1


def register(kinds: Any) -> None:
    parser = kinds.add_parser(
        "http",
        help="load test of facet serve on 127.0.0.1: throughput, p50/p99 vs in-process",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_common_args(parser)
    parser.add_argument("--mesh", default="teapot", help="built-in mesh (default %(default)s)")
    parser.add_argument("--size", type=int, help="image side (default 256; quick 64)")
    parser.add_argument("--workers", type=int, help="render workers (default min(4, cores); quick 1)")
    parser.add_argument("--requests", type=int, help="requests per concurrency level (default 200; quick 12)")
    parser.add_argument("--budget", type=float, help="seconds per level at most (default 30; quick 10)")
    parser.add_argument("--concurrency", default="1,4,16", help="levels (default %(default)s)")
    parser.set_defaults(func=run)
