"""Before/after of one patch: the same command run alternately on two clean worktrees of HEAD,
one with the patch applied (``git apply``), so that a busy machine slows both alike.

    python bench/patches/ab.py --patch bench/patches/01-stl-numpy-fast-path.diff --repeat 7 \\
        -- {python} -m app.cli render /tmp/m.stl -o {tmp}/out.png --size 256

``{python}`` is Facet's interpreter, ``{tmp}`` a scratch folder per side. Each side runs in its
worktree (the current directory and PYTHONPATH: both win over the editable install), so
relative paths such as bench/peers/facet_peer.py are the worktree's. Reported: median wall time and peak RSS
(wait4) of the command, its CPU time (user + sys, children included: steadier than wall time on a
shared machine), and the median of every ``*ms`` field of the rows in a ``RESULT`` line it
prints (bench/peers/facet_peer.py warm and stages). Give data files as absolute paths.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULT_MARK = "RESULT "


def worktree(repo: Path, where: Path, patches: list[Path]) -> None:
    subprocess.run(["git", "-C", str(repo), "worktree", "add", "-q", "--detach", str(where), "HEAD"],
                   check=True)
    for patch in patches:
        subprocess.run(["git", "-C", str(where), "apply", str(patch.resolve())], check=True)
    # the data packages live outside app/ (pyproject's package-dir), and the editable install maps
    # them to the main checkout: without these links both sides would load main's shaders
    (where / "app" / "glsl").symlink_to("../shaders")
    (where / "app" / "mesh_data").symlink_to("../meshes")


def once(cmd: list[str], env: dict[str, str], cwd: Path) -> tuple[float, float, dict[str, float], float]:
    start = time.perf_counter()
    with tempfile.TemporaryFile() as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.DEVNULL, env=env, cwd=cwd)
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        except BaseException:
            proc.kill()
            raise
        wall = time.perf_counter() - start
        if os.waitstatus_to_exitcode(status) != 0:
            raise SystemExit(f"failed: {' '.join(cmd)}")
        out.seek(0)
        text = out.read().decode(errors="replace")
    ms: dict[str, float] = {}
    for line in text.splitlines():
        if line.startswith(RESULT_MARK):
            result = json.loads(line[len(RESULT_MARK):])
            for row in result.get("warm", []) + result.get("stages", []):
                for key, value in row.items():
                    if key.endswith("ms") and key != "ms_p90":
                        ms[f"{row['mesh']} {row['size']} {key}"] = value
    return wall, usage.ru_maxrss / 1024.0, ms, usage.ru_utime + usage.ru_stime


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--patch", action="append", required=True, type=Path,
                   help="repeat to apply several in order; 'none' measures --env alone")
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--env", action="append", default=[], help="NAME=VALUE for the 'after' side only "
                   "(with --patch none: an environment change measured on its own)")
    p.add_argument("cmd", nargs=argparse.REMAINDER)
    args = p.parse_args()
    cmd = args.cmd[1:] if args.cmd[:1] == ["--"] else args.cmd
    repo = Path(subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True, text=True,
                               check=True).stdout.strip())
    scratch = Path(tempfile.mkdtemp(prefix="facet-ab-"))
    patches = [p for p in args.patch if str(p) != "none"]
    sides: dict[str, tuple[Path, list[Path]]] = {"before": (scratch / "before", []),
                                                 "after": (scratch / "after", patches)}
    results: dict[str, list[tuple[float, float, dict[str, float], float]]] = {"before": [], "after": []}
    try:
        for name, (tree, side_patch) in sides.items():
            worktree(repo, tree, side_patch)
            (scratch / f"tmp-{name}").mkdir()
        for i in range(args.repeat + 1):
            for name, (tree, _) in sides.items():
                env = dict(os.environ, PYTHONPATH=str(tree))
                if name == "after":
                    env.update(kv.split("=", 1) for kv in args.env)
                tmp = scratch / f"tmp-{name}"
                for leftover in tmp.iterdir():
                    shutil.rmtree(leftover) if leftover.is_dir() else leftover.unlink()
                argv = [a.format(python=sys.executable, tmp=tmp) for a in cmd]
                run = once(argv, env, tree)
                if i:  # the first round warms the file cache and Mesa's shader cache
                    results[name].append(run)
    finally:
        for tree, _ in sides.values():
            subprocess.run(["git", "-C", str(repo), "worktree", "remove", "--force", str(tree)],
                           capture_output=True)
        shutil.rmtree(scratch, ignore_errors=True)
    summary = {}
    for name, runs in results.items():
        summary[name] = {"wall_ms": statistics.median(r[0] for r in runs) * 1e3,
                         "rss_mb": statistics.median(r[1] for r in runs),
                         "cpu_ms": statistics.median(r[3] for r in runs) * 1e3,
                         "ms": {k: statistics.median(r[2][k] for r in runs) for k in runs[0][2]}}
    b, a = summary["before"], summary["after"]
    names = " + ".join(p.name for p in patches) or "none"
    print(f"patch {names}  env {' '.join(args.env) or '-'}  repeat {args.repeat}  "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"  command: {' '.join(cmd)}")
    print(f"  wall  {b['wall_ms']:8.1f} ms -> {a['wall_ms']:8.1f} ms  ({a['wall_ms'] / b['wall_ms']:.2f}x)")
    print(f"  cpu   {b['cpu_ms']:8.1f} ms -> {a['cpu_ms']:8.1f} ms  ({a['cpu_ms'] / b['cpu_ms']:.2f}x)"
          "  (user + sys of the process and its children)")
    print(f"  rss   {b['rss_mb']:8.1f} MB -> {a['rss_mb']:8.1f} MB")
    for key, x in b["ms"].items():
        y = a["ms"][key]
        print(f"  {key:32s} {x:8.2f} ms -> {y:8.2f} ms  ({y / x if x else float('nan'):.2f}x)")
    print(RESULT_MARK + json.dumps(summary))


if __name__ == "__main__":
    main()
