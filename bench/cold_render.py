"""Cold `facet render MESH --size 512 -v`, trees side by side (issue 21's before/after table).

    .venv/bin/python bench/cold_render.py MESH.stl [MESH.stl ...] [--tree DIR ...] [--repeat 3]
        [--size 512] [-- extra facet render flags]

Each tree (default: this one) runs as ``python -c 'from app.cli.main import main; ...'`` with
PYTHONPATH=tree, so an unpacked older commit (``git archive REV | tar -x -C DIR``) is measured
with the same interpreter and packages. Runs alternate between the trees, round after round, so
the machine's drift hits all. Prints, per mesh and tree: median wall time, median peak RSS (GNU
time's %M, through bench/peers/runner.py's run_process), median CPU time, and the stage split
that `-v` reported in the median run.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent / "peers"))
import runner  # noqa: E402

HERE = Path(__file__).resolve().parent.parent
STAGES = re.compile(r"(setup|upload|draw|readback|plan|tone|encode|total) ([\d.]+) ms")


def command(mesh: str, out: str, size: int, extra: list[str]) -> list[str]:
    code = "import sys; from app.cli.main import main; sys.exit(main(sys.argv[1:]))"
    return [sys.executable, "-c", code, "render", mesh, "-o", out, "--size", str(size), "-v", *extra]


def main(argv: list[str]) -> int:
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("meshes", nargs="+")
    parser.add_argument("--tree", action="append", type=Path)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--size", type=int, default=512)
    args = parser.parse_args(argv[:argv.index("--")] if "--" in argv else argv)
    trees = args.tree or [HERE]
    for mesh in args.meshes:
        runs: dict[Path, list[runner.Run]] = {tree: [] for tree in trees}
        with tempfile.TemporaryDirectory() as tmp:
            for _ in range(args.repeat):
                for tree in trees:
                    env = {**os.environ, "PYTHONPATH": str(tree)}
                    cmd = command(mesh, f"{tmp}/out.png", args.size, extra)
                    run = runner.run_process(cmd, 600.0, env)
                    if run.rc != 0:
                        print(f"{mesh} {tree}: {run.error()}", file=sys.stderr)
                        return 1
                    runs[tree].append(run)
        for tree, done in runs.items():
            median = sorted(done, key=lambda r: r.wall_s)[len(done) // 2]
            found = STAGES.findall(median.stderr + median.stdout)
            stages = ", ".join(f"{k} {float(v) / 1000:.2f}" for k, v in found)
            print(f"{Path(mesh).name} [{tree}]: wall {statistics.median(r.wall_s for r in done):.2f} s, "
                  f"RSS {statistics.median(r.rss_mb for r in done):.0f} MB, "
                  f"CPU {statistics.median(r.cpu_s for r in done):.2f} s; stages (s) {stages}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
