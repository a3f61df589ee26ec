"""A bounded soak (``facet bench soak``, its own server on 127.0.0.1): 2,000 mixed valid and hostile
requests at concurrency 2 x workers. No request dropped, no corrupt image, no 5xx, every hostile
request refused with its expected 4xx, the golden re-renders byte-identical, worker memory and GL
objects bounded.

Bounds: none is on time (the 300 s is a hang guard: the soak took 64-79 s on a loaded 2-core
machine; its work is that of 2,000 small renders). Memory growth after the warm-up, < 64 MiB per
worker, is a budget from the work: every cache is bounded and the soak's meshes are small, so
growth is allocator noise (0.1 MB measured per worker); a leak of one mesh or image per request
(2,000 of them) is far past it. GL objects (65-70 of 400) and the server's file descriptors (19 of
100) are counts, the same on any machine."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.server import ROOT, serve_env


def test_bounded_soak(tmp_path):
    command = [
        sys.executable,
        "-m",
        "app.cli",
        "bench",
        "soak",
        "--requests",
        "2000",
        "--workers",
        "2",
        "--golden-every",
        "500",
        "--sample-every",
        "250",
        "--out",
        str(tmp_path),
    ]
    run = subprocess.run(command, capture_output=True, text=True, cwd=ROOT, env=serve_env(), timeout=300)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    result = json.loads((tmp_path / "soak.json").read_text())
    summary = result["summary"]
    assert summary["requests"] == 2000
    assert summary["errors"] == {}
    assert summary["by_kind"]["hostile-file"] >= 40 and summary["by_kind"]["upload"] >= 50
    checks = result["golden_checks"]
    assert len(checks) == 5 and all(c["identical"] for c in checks)
    assert set(summary["restarts"]) <= {"recycle"}
    growth = [process["growth_mb"] for slot in summary["rss_growth_after_warmup"].values()
              for process in slot.values()]
    print(f"\nRSS growth after warm-up, MB: {growth}; last sample {result['rows'][-1]}")
    assert growth and max(growth) < 64
    last = result["rows"][-1]
    assert last["w0_gl"] < 400 and last["w1_gl"] < 400
    assert last["server_fds"] < 100
