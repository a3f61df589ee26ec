"""``facet bench scaling --peers LIST``: cold time and peak RSS against triangle count, Facet and
each peer of ``facet bench peers`` in one run (bench/peers/scaling_rows.py does the work; the
meshes are tori of 10 k ... 4.9 M triangles). Writes ``scaling-peers.json``/``.csv``/``.txt``
under ``--out`` and, with ``--plot PNG``, the log-log plot (matplotlib: the bench extra).
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import sys
import tempfile
from pathlib import Path

from app.bench._common import write_results
from app.bench.peers import PEERS_DIR, load_runner


def run_peers(args: argparse.Namespace) -> int:
    runner = load_runner()  # puts bench/peers on sys.path
    rows_module = importlib.import_module("scaling_rows")
    quick = args.quick
    points = [int(p) for p in args.points.split(",")] if args.points else (
        [10_000, 40_000] if quick else list(rows_module.POINTS))
    names = [n.strip() for n in args.peers.split(",") if n.strip()]
    bench_python = args.bench_python or str(PEERS_DIR.parent / ".venv" / "bin" / "python")

    def log(text: str) -> None:
        print(f"facet bench scaling: {text}", file=sys.stderr, flush=True)

    runners = runner.find_runners(names, bench_python, log)
    facet_cli = runners["facet"].facet_cli if "facet" in runners else [sys.executable, "-m", "app.cli"]
    env = next(iter(runners.values())).env if runners else {}
    machine = runner.machine(facet_cli, env)
    workdir = Path(tempfile.mkdtemp(prefix="facet-scaling-"))
    try:
        tori = rows_module.write_tori(workdir, points)
        rows, notes = rows_module.measure(runners, tori, args.size, args.repeat, args.timeout,
                                          runner.run_process, log)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    machine["load_average_end"] = list(os.getloadavg())
    text = rows_module.table(rows)
    print(f"machine: {machine.get('cpu')} ({machine.get('cores')} cores), GL {machine.get('gl_renderer')}; "
          f"load average {machine.get('load_average')} at start, {machine['load_average_end']} at end")
    print(f"cold thumbnail at {args.size}², tori, wall s / peak RSS MB (median of {args.repeat}):")
    print(text)
    for note in notes:
        print(f"note: {note}")
    settings = {"quick": quick, "size": args.size, "repeat": args.repeat, "points": points,
                "runners": list(runners), "skipped": [n for n in names if n not in runners]}
    paths = write_results(Path(args.out), "scaling-peers", machine, settings, rows, notes=notes, table=text)
    (Path(args.out) / "scaling-peers.txt").write_text(text + "\n")
    if args.plot:
        title = f"cold {args.size}² thumbnail of a torus; {machine.get('cpu')}, {machine.get('cores')} cores"
        rows_module.plot(rows, Path(args.plot), title)
        paths.append(Path(args.plot))
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def add_peer_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--peers", help="comma-separated runners of `facet bench peers` (facet, floor, "
                        "floor-validate, vtk, f3d, pyrender): cold time and RSS against triangles instead")
    parser.add_argument("--points", help="--peers: comma-separated triangle counts (default 10k ... 4.9M)")
    parser.add_argument("--size", type=int, default=512, help="--peers: image side (default %(default)s)")
    parser.add_argument("--repeat", type=int, default=1, help="--peers: cold runs per point, median kept")
    parser.add_argument("--timeout", type=float, default=600.0, help="--peers: seconds per process")
    parser.add_argument("--plot", help="--peers: write the log-log plot here (PNG; needs matplotlib)")
    parser.add_argument("--bench-python", help="--peers: the peers' interpreter (default bench/.venv)")
