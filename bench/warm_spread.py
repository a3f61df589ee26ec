"""Warm small frames, frame by frame: Facet's and the floor's distributions in one run (issue 21 item 5).

    .venv/bin/python bench/warm_spread.py [--mesh ico1k] [--size 256] [--frames 200] [--rounds 3]
        [--variants base,gc-freeze,lp1,lp2] [--json OUT]

Each (runner, variant) is a child process timing ``frames`` warm frames (render + readback to
host memory, after 20 untimed ones) one by one; the children run in turn, round after round, so
the machine's drift hits all. Variants: ``base`` (as the product runs), ``gc-freeze``
(``gc.freeze()`` after warm-up and the collector off during the timed frames), ``lp1``/``lp2``
(``LP_NUM_THREADS=1``/``2``: llvmpipe's rasteriser threads), ``gc-lp1`` (both). Prints per
(runner, variant): median, p10, p90, IQR and max in ms over every frame of every round, and
facet/floor of the medians and p90s, for wall time and for the process's CPU time (all threads).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "peers"))
sys.path.insert(0, str(HERE))
import _common as common  # noqa: E402
import runner as peers_runner  # noqa: E402

WARMUP = 20
VARIANTS = {"base": ({}, False), "gc-freeze": ({}, True), "lp1": ({"LP_NUM_THREADS": "1"}, False),
            "lp2": ({"LP_NUM_THREADS": "2"}, False), "gc-lp1": ({"LP_NUM_THREADS": "1"}, True)}


def child(which: str, mesh: str, size: int, frames: int, freeze: bool) -> dict[str, list[float]]:
    """Wall and CPU seconds (every thread of this process: llvmpipe's rasterisers included) of
    each timed frame."""
    if which == "facet":
        import facet_peer

        peer = facet_peer.Facet(size)
    else:
        import floor

        peer = floor.Floor(size)
    peer.load(mesh)
    for _ in range(WARMUP):
        peer.frame()
    if freeze:
        gc.collect()
        gc.freeze()
        gc.disable()
    wall, cpu = [], []
    for _ in range(frames):
        t, c = time.perf_counter(), time.process_time()
        peer.frame()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return {"wall": wall, "cpu": cpu}


def quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * (len(ordered) - 1) + 0.5))]


def summary(samples: list[float]) -> dict[str, float]:
    ms = [s * 1e3 for s in samples]
    return {"median": statistics.median(ms), "p10": quantile(ms, 0.1), "p90": quantile(ms, 0.9),
            "iqr": quantile(ms, 0.75) - quantile(ms, 0.25), "max": max(ms), "frames": len(ms)}


def measure(mesh: str, size: int, frames: int, rounds: int, variants: list[str]) -> dict:
    """{"runner variant": {"wall": summary, "cpu": summary}} over every frame of every round."""
    taken: dict[str, dict[str, list[float]]] = {}
    for _ in range(rounds):
        for variant in variants:
            env_extra, freeze = VARIANTS[variant]
            for which in ("facet", "floor"):
                cmd = [sys.executable, __file__, "child", which, mesh, str(size), str(frames),
                       "1" if freeze else "0"]
                run = peers_runner.run_process(cmd, 600.0, {**os.environ, **env_extra})
                result = run.result()
                if run.rc != 0 or result is None:
                    raise SystemExit(f"{which} {variant}: {run.error()}")
                into = taken.setdefault(f"{which} {variant}", {"wall": [], "cpu": []})
                for clock in into:
                    into[clock].extend(result[clock])
    return {key: {clock: summary(s) for clock, s in clocks.items()} for key, clocks in taken.items()}


def table(result: dict, variants: list[str], clock: str) -> str:
    """One clock's distributions (ms), facet/floor on the floor's line."""
    lines = [f"{clock + ' ms':20s} {'median':>7s} {'p10':>7s} {'p90':>7s} {'IQR':>6s} {'max':>7s}"
             f" {'frames':>6s}  facet/floor median, p90"]
    for variant in variants:
        for which in ("facet", "floor"):
            r = result[f"{which} {variant}"][clock]
            line = (f"{which + ' ' + variant:20s} {r['median']:7.2f} {r['p10']:7.2f} {r['p90']:7.2f} "
                    f"{r['iqr']:6.2f} {r['max']:7.2f} {r['frames']:6d}")
            if which == "floor":
                f = result[f"facet {variant}"][clock]
                line += f"  {f['median'] / r['median']:.2f}, {f['p90'] / r['p90']:.2f}"
            lines.append(line)
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if argv and argv[0] == "child":
        which, mesh, size, frames, freeze = argv[1:6]
        samples = child(which, mesh, int(size), int(frames), freeze == "1")
        print(common.RESULT_MARK + json.dumps(samples))
        return 0
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--mesh", default="ico1k", help="a runner mesh name or an STL path")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--frames", type=int, default=200)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--variants", default="base,gc-freeze,lp1,lp2")
    p.add_argument("--json")
    a = p.parse_args(argv)
    mesh = a.mesh
    if not mesh.endswith(".stl"):
        folder = Path(os.environ.get("TMPDIR", "/tmp")) / "facet-warm-spread"
        folder.mkdir(exist_ok=True)
        mesh = peers_runner.write_meshes(folder, [mesh])[mesh]["path"]
    variants = a.variants.split(",")
    start_load = os.getloadavg()
    result = measure(mesh, a.size, a.frames, a.rounds, variants)
    print(f"{Path(mesh).stem} {a.size}²: {a.frames} frames x {a.rounds} rounds; load average "
          f"{start_load[0]:.1f} at start, {os.getloadavg()[0]:.1f} at end")
    print(table(result, variants, "wall"))
    print(table(result, variants, "cpu"))
    if a.json:
        Path(a.json).write_text(json.dumps({"mesh": mesh, "size": a.size, "result": result,
                                            "load": [start_load, os.getloadavg()]}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
