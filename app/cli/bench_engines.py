"""``facet bench engines``: the batch engines' thumbnails/s on the same files, one run each,
local (worker processes) then Ray Data (a local cluster, ``--address local``, or a running one),
with what the driver itself spent: its CPU seconds and its peak resident memory.

The files are ``--files`` small closed meshes (icospheres of 320 triangles, each scaled a little
differently so that every file and PNG is distinct), rendered at ``--size``². The machine's load
average is printed with the rows: on a shared machine the numbers move with it. (It lives in
app/cli, not app/bench: app.bench may not import app.batch, its sibling layer.)
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import trimesh

from app.batch import thumbnails
from app.bench._common import describe_machine, format_table, machine_info, write_results

COLUMNS = [
    ("engine", "engine", "s"), ("files", "files", "d"), ("size", "size", "d"), ("jobs", "jobs", "d"),
    ("seconds", "seconds", ".1f"), ("per_s", "thumbs/s", ".1f"), ("vs_local", "vs local", ".2f"),
    ("driver_cpu_s", "driver cpu s", ".1f"), ("driver_rss_mb", "driver peak rss MB", ".0f"),
    ("load", "load avg", ".1f"),
]


def make_files(folder: Path, count: int) -> None:
    base = trimesh.creation.icosphere(subdivisions=2)
    for index in range(count):
        mesh = base.copy().apply_scale(1.0 + index * 1e-4)
        (folder / f"m{index:05d}.stl").write_bytes(mesh.export(file_type="stl"))


def measure(engine: str, src: Path, out: Path, args: argparse.Namespace) -> dict[str, Any]:
    """One run; the driver's CPU (user + system) and peak RSS (ru_maxrss: of the whole process)."""
    before = resource.getrusage(resource.RUSAGE_SELF)
    start = time.perf_counter()
    summary = thumbnails([src], out, size=args.size, jobs=args.jobs, engine=engine,
                         address=args.address if engine == "ray" else None, progress=False)
    seconds = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_SELF)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"engine": engine, "files": summary.files, "size": args.size, "jobs": args.jobs,
            "seconds": seconds, "per_s": summary.succeeded / seconds, "failed": summary.failed,
            "driver_cpu_s": cpu, "driver_rss_mb": after.ru_maxrss / 1024, "load": os.getloadavg()[0]}


def run(args: argparse.Namespace) -> int:
    rows = []
    with tempfile.TemporaryDirectory(prefix="facet-bench-engines-") as tmp:
        src = Path(tmp) / "in"
        src.mkdir()
        make_files(src, args.files)
        for engine in ("local", "ray"):
            rows.append(measure(engine, src, Path(tmp) / engine, args))
    for row in rows:
        row["vs_local"] = row["per_s"] / rows[0]["per_s"]
    machine = machine_info(None)
    print(f"machine: {describe_machine(machine)}; load average before: {rows[0]['load']:.1f}")
    print(f"facet bench engines: {args.files} files at {args.size}², {args.jobs} workers/actors")
    print(format_table(rows, COLUMNS))
    settings = {"files": args.files, "size": args.size, "jobs": args.jobs, "address": args.address}
    for path in write_results(args.out, "engines", machine, settings, rows) if args.out else []:
        print(f"wrote {path}", file=sys.stderr)
    return 0


def register(kinds: Any) -> None:
    parser = kinds.add_parser("engines", help="thumbnails/s of the local and the Ray Data engine",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--files", type=int, default=1000, help="meshes (default %(default)s)")
    parser.add_argument("--size", type=int, default=256, help="image size (default %(default)s)")
    parser.add_argument("--jobs", type=int, default=2, help="workers / actors (default %(default)s)")
    parser.add_argument("--address", default="local", help="Ray: local (default) or a cluster's address")
    parser.add_argument("--out", type=Path, default=None, help="write the rows as JSON and CSV here")
    parser.set_defaults(func=run)
