"""``facet bench soak --requests N --concurrency C``: a bounded soak of the HTTP service on 127.0.0.1.

It starts its own ``facet serve`` (free port, never another host), then sends N requests from C
concurrent clients, walking a fixed mix of valid and hostile requests (app/bench/_soak_mix.py).
It reports errors by kind (dropped = no answer; corrupt = a valid render whose PNG does not decode
to its size; 5xx on valid requests; unexpected statuses), the resident memory of every worker over
time and its growth after warm-up, open file descriptors of the server and its workers, the GL
objects each worker's renderer holds (from /metrics), worker restarts by reason, and every
``--golden-every`` requests a re-render of a fixed scene compared byte for byte with the first one.
Writes soak.json/soak.csv (one row per sample).
"""

from __future__ import annotations

import argparse
import asyncio
import os
import re
import time
from pathlib import Path
from typing import Any

from app.bench._common import add_common_args, format_table, write_results
from app.bench._soak_mix import Request, build_mix, check
from app.bench.http import _Server  # the bench package's server starter
from app.pool.process import open_fds, rss_bytes

GOLDEN = ("/v1/render/teapot", {"width": 96, "height": 96, "samples": 2, "ks": 0.6, "m": 30})
SAMPLE = re.compile(r"^(facet_worker_\w+|facet_worker_restarts_total)\{([^}]*)\} ([0-9.e+-]+)$", re.M)


def parse_metrics(text: str) -> dict[str, Any]:
    """Per-slot worker gauges and restart counts out of the Prometheus text."""
    workers: dict[str, dict[str, float]] = {}
    restarts: dict[str, float] = {}
    for name, labels, value in SAMPLE.findall(text):
        tags = dict(re.findall(r'(\w+)="([^"]*)"', labels))
        if name == "facet_worker_restarts_total":
            restarts[tags["reason"]] = float(value)
        elif "slot" in tags:
            key = name.removeprefix("facet_worker_") + (f".{tags['kind']}" if "kind" in tags else "")
            workers.setdefault(tags["slot"], {})[key] = float(value)
    return {"workers": workers, "restarts": restarts}


class Soak:
    def __init__(self, url: str, server_pid: int, requests: int, concurrency: int, golden_every: int):
        self.url, self.server_pid = url, server_pid
        self.requests, self.concurrency, self.golden_every = requests, concurrency, golden_every
        self.mix = build_mix()
        self.issued = self.done = 0
        self.errors: dict[str, int] = {}
        self.by_kind: dict[str, int] = {}
        self.samples: list[dict[str, Any]] = []
        self.golden: bytes | None = None
        self.golden_checks: list[dict[str, Any]] = []
        self.next_golden = golden_every

    async def _send(self, client: Any, request: Request) -> None:
        try:
            response = await client.request(
                request.method,
                request.path,
                params=request.params or None,
                json=request.json,
                files=request.files,
                headers=request.headers,
            )
        except Exception as exc:  # no answer at all: dropped
            self.errors[f"dropped-{type(exc).__name__}"] = (
                self.errors.get(f"dropped-{type(exc).__name__}", 0) + 1
            )
            return
        problem = check(
            request, response.status_code, response.headers.get("content-type", ""), response.content
        )
        if problem is not None:
            key = f"{request.kind}:{problem}"
            self.errors[key] = self.errors.get(key, 0) + 1

    async def _golden(self, client: Any) -> None:
        response = await client.get(GOLDEN[0], params=GOLDEN[1])
        if self.golden is None:
            self.golden = response.content if response.status_code == 200 else None
            return
        same = response.status_code == 200 and response.content == self.golden
        self.golden_checks.append({"after": self.done, "status": response.status_code, "identical": same})

    async def _sample(self, client: Any, start: float) -> None:
        metrics = parse_metrics((await client.get("/metrics")).text)
        ready = (await client.get("/readyz")).json()
        pids = {str(w["slot"]): w["pid"] for w in ready["workers"]}
        row: dict[str, Any] = {
            "t_s": round(time.perf_counter() - start, 1),
            "requests": self.done,
            "server_rss_mb": round(rss_bytes(self.server_pid) / 1048576, 1),
            "server_fds": open_fds(self.server_pid),
            "restarts": sum(metrics["restarts"].values()),
        }
        for slot, gauges in sorted(metrics["workers"].items()):
            row[f"w{slot}_pid"] = pids.get(slot)
            row[f"w{slot}_rss_mb"] = round(gauges.get("rss_bytes", 0) / 1048576, 1)
            row[f"w{slot}_fds"] = int(gauges.get("open_fds", 0))
            row[f"w{slot}_gl"] = int(sum(v for k, v in gauges.items() if k.startswith("gl_objects")))
        row["restart_reasons"] = metrics["restarts"]
        self.samples.append(row)

    async def run(self, sample_every: int) -> float:
        import httpx

        limits = httpx.Limits(
            max_connections=self.concurrency + 2, max_keepalive_connections=self.concurrency + 2
        )
        async with httpx.AsyncClient(base_url=self.url, limits=limits, timeout=60.0) as client:
            start = time.perf_counter()
            await self._golden(client)
            await self._sample(client, start)
            next_sample = sample_every

            async def user() -> None:
                nonlocal next_sample
                while self.issued < self.requests:
                    request = self.mix[self.issued % len(self.mix)]
                    self.issued += 1
                    self.by_kind[request.kind] = self.by_kind.get(request.kind, 0) + 1
                    await self._send(client, request)
                    self.done += 1
                    if self.done >= self.next_golden:
                        self.next_golden += self.golden_every
                        await self._golden(client)
                    if self.done >= next_sample:
                        next_sample += sample_every
                        await self._sample(client, start)

            await asyncio.gather(*(user() for _ in range(self.concurrency)))
            await self._golden(client)
            await self._sample(client, start)
            return time.perf_counter() - start


def growth(samples: list[dict[str, Any]], warm_fraction: float = 0.2) -> dict[str, Any]:
    """RSS growth of each worker process (by pid) from the first sample after warm-up to its last."""
    cut = samples[0]["requests"] + warm_fraction * (samples[-1]["requests"] - samples[0]["requests"])
    out: dict[str, Any] = {}
    for key in [k for k in samples[0] if k.endswith("_pid")]:
        slot = key.removesuffix("_pid")
        series: dict[int, list[tuple[int, float]]] = {}
        for row in samples:
            if row.get(key) is not None and row["requests"] >= cut:
                series.setdefault(row[key], []).append((row["requests"], row.get(f"{slot}_rss_mb", 0.0)))
        out[slot] = {
            str(pid): {
                "from_mb": s[0][1],
                "to_mb": s[-1][1],
                "growth_mb": round(s[-1][1] - s[0][1], 1),
                "requests": s[-1][0] - s[0][0],
            }
            for pid, s in series.items()
            if len(s) >= 2
        }
    return out


def run(args: argparse.Namespace) -> int:
    workers = args.workers
    concurrency = args.concurrency or 2 * workers
    requests = args.requests or (2000 if args.quick else 50_000)
    overrides = {"FACET_WORKER_MAX_RENDERS": str(args.max_renders)} if args.max_renders else {}
    saved = {k: os.environ.get(k) for k in overrides}
    os.environ.update(overrides)
    try:
        server = _Server(workers, args.backend)
    finally:
        for key, value in saved.items():
            os.environ.pop(key, None) if value is None else os.environ.__setitem__(key, value)
    try:
        server.wait_ready()
        soak = Soak(server.url, server.proc.pid, requests, concurrency, args.golden_every)
        seconds = asyncio.run(soak.run(args.sample_every))
    finally:
        server.stop()
    identical = sum(1 for g in soak.golden_checks if g["identical"])
    summary = {
        "requests": soak.done,
        "seconds": round(seconds, 1),
        "rate": round(soak.done / seconds, 1),
        "errors": soak.errors,
        "by_kind": soak.by_kind,
        "golden": f"{identical}/{len(soak.golden_checks)} identical",
        "restarts": soak.samples[-1]["restart_reasons"],
        "rss_growth_after_warmup": growth(soak.samples),
    }
    print(
        f"facet bench soak: {soak.done} requests in {seconds:.0f} s ({summary['rate']} req/s), "
        f"{workers} workers, concurrency {concurrency}"
    )
    columns = [
        ("requests", "requests", "d"),
        ("server_rss_mb", "server MB", ".1f"),
        ("server_fds", "fds", "d"),
    ]
    for slot in range(workers):
        columns += [
            (f"w{slot}_rss_mb", f"w{slot} MB", ".1f"),
            (f"w{slot}_fds", f"w{slot} fds", "d"),
            (f"w{slot}_gl", f"w{slot} GL", "d"),
        ]
    print(format_table(soak.samples, [*columns, ("restarts", "restarts", ".0f")]))
    for key in ("errors", "golden", "restarts", "rss_growth_after_warmup"):
        print(f"{key}: {summary[key]}")
    settings = {
        "workers": workers,
        "concurrency": concurrency,
        "requests": requests,
        "golden_every": args.golden_every,
        "max_renders": args.max_renders,
    }
    paths = write_results(
        Path(args.out),
        "soak",
        {"cores": os.cpu_count()},
        settings,
        soak.samples,
        summary=summary,
        golden_checks=soak.golden_checks,
    )
    print("wrote " + ", ".join(str(p) for p in paths))
    ok = not soak.errors and identical == len(soak.golden_checks) and soak.golden is not None
    return 0 if ok else 1


def register(kinds: Any) -> None:
    parser = kinds.add_parser(
        "soak",
        help="bounded soak of facet serve on 127.0.0.1: valid and hostile requests, leaks, golden",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_common_args(parser)
    parser.add_argument("--requests", type=int, help="requests in all (default 50000; quick 2000)")
    parser.add_argument("--concurrency", type=int, help="concurrent clients (default 2 x workers)")
    parser.add_argument("--workers", type=int, default=2, help="render workers (default %(default)s)")
    parser.add_argument("--golden-every", type=int, default=1000, help="re-render the fixed scene this often")
    parser.add_argument("--sample-every", type=int, default=500, help="read /metrics this often (requests)")
    parser.add_argument("--max-renders", type=int, help="FACET_WORKER_MAX_RENDERS (default: the server's)")
    parser.set_defaults(func=run)
