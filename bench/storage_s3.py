"""The local batch engine on ``s3://`` (an S3-compatible server on 127.0.0.1: moto's server mode,
tests/s3server.py) against the same files on disk, in one run: thumbnails/s of each, and their
ratio (issue 22: within 1.2x). Runs alternate disk and S3 so that load from elsewhere falls on
both alike; each run writes to a fresh output (nothing is skipped).

    python bench/storage_s3.py [--files 400] [--size 256] [--jobs 2] [--rounds 2] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
from pathlib import Path

import trimesh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.batch import thumbnails  # noqa: E402
from tests.s3server import S3Server, s3_environment  # noqa: E402

BUCKET = "facet-bench"


def small_meshes(count: int) -> dict[str, bytes]:
    """``count`` small binary STLs (80-1280 triangles), 100 to a folder."""
    shapes = [trimesh.creation.icosphere(subdivisions=level).export(file_type="stl") for level in (1, 2, 3)]
    return {f"d{i // 100:03d}/m{i:05d}.stl": shapes[i % len(shapes)] for i in range(count)}


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--files", type=int, default=400)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--json", help="write the numbers here")
    args = parser.parse_args(argv)
    files = small_meshes(args.files)
    rates: dict[str, list[float]] = {"disk": [], "s3": []}
    server_cpu: dict[str, list[float]] = {"disk": [], "s3": []}  # seconds the moto process ran
    with tempfile.TemporaryDirectory() as tmp, S3Server() as s3, s3_environment(s3):
        s3.make_bucket(BUCKET)
        fs = s3.filesystem()
        for rel, data in files.items():
            (Path(tmp) / "in" / rel).parent.mkdir(parents=True, exist_ok=True)
            (Path(tmp) / "in" / rel).write_bytes(data)
            fs.pipe_file(f"{BUCKET}/in/{rel}", data)
        for round_ in range(args.rounds):
            for where, source, out in (("disk", f"{tmp}/in", f"{tmp}/out{round_}"),
                                       ("s3", f"s3://{BUCKET}/in", f"s3://{BUCKET}/out{round_}")):
                cpu = cpu_seconds(s3.proc.pid)
                summary = thumbnails(source, out, jobs=args.jobs, size=args.size, progress=False)
                assert summary.succeeded == args.files, summary.line()
                rates[where].append(summary.thumbnails_per_s)
                server_cpu[where].append(cpu_seconds(s3.proc.pid) - cpu)
                print(f"{where:5s} round {round_}: {summary.line()}; the S3 server used "
                      f"{server_cpu[where][-1]:.1f} s of CPU", flush=True)
    best = {where: max(values) for where, values in rates.items()}
    result = {
        "files": args.files, "size": args.size, "jobs": args.jobs, "rounds": args.rounds,
        "thumbnails_per_s": rates, "best": best,
        "median": {w: statistics.median(v) for w, v in rates.items()},
        "s3_server_cpu_s": server_cpu,
        "disk_over_s3": best["disk"] / best["s3"],
    }
    print(f"best: disk {best['disk']:.1f}/s, s3 {best['s3']:.1f}/s; disk/s3 = {result['disk_over_s3']:.2f}x "
          "(target <= 1.2)")
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
