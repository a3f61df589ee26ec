"""The side-by-side run: Facet, the floor (bench/floor.py) and each installed peer on the same
files, sizes and machine, in one run, every process bounded by a timeout.

Measured per runner: warm frame (render + readback in process, median of N after 2 untimed; the
runners take turns for R rounds and the median of the rounds is kept, so the machine's drift
does not favour whichever ran in a fast minute),
cold thumbnail (one process, file -> PNG on disk: wall time and peak RSS from wait4, median of R),
batch throughput (B files of mixed meshes -> PNGs: thumbnails/s of the whole run, one process
and one process per core). Facet runs as its product does: ``facet render`` for the cold
thumbnail, ``facet thumbs -j 1|cores --preset none`` for the batch (the floor's one light, not the
studio preset's three and its float16 sRGB target), ``GLRenderer.render`` for the warm frame.
Peers run in the bench venv (``bench/.venv``) as subprocesses; a peer that is not installed
is skipped with a message. Only the standard library and numpy here (Facet's venv runs this).
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
sys.path.insert(0, str(HERE))
import _common as common  # noqa: E402
import acceptance  # noqa: E402

RUNNERS = ("facet", "facet-patched", "floor", "floor-validate", "pyrender", "vtk", "f3d", "stl-thumb")
PARTS = ("warm", "cold", "batch", "stages")
LEADS = ("facet", "facet-patched")
VALIDATING_FLOOR = "floor-validate"  # bench/floor.py --validate: the floor the acceptance ratios use
FLOORS = ("floor", VALIDATING_FLOOR)  # the rows each table compares with the others
SCRIPT_PEERS = {"pyrender": "pyrender_peer.py", "vtk": "vtk_peer.py", "f3d": "f3d_peer.py"}
IMPORTS = {"pyrender": "import pyrender, trimesh", "vtk": "import vtkmodules.vtkRenderingOpenGL2",
           "f3d": "import f3d"}
INSTALL_HINT = "bench/.venv/bin/pip install -r bench/peers/requirements.txt"
STL_THUMB_HINT = "cargo install stl-thumb --root bench/.tools/stl-thumb"


@dataclass
class Plan:
    sizes: list[int] = field(default_factory=lambda: [256, 1024])
    meshes: list[str] = field(default_factory=lambda: ["ico1k", "ico100k", "ico1m",
                                                       "teapot6k", "teapot100k", "teapot1m"])
    warm_frames: int = 20
    warm_rounds: int = 3  # the runners take turns, round after round: the machine's drift hits all
    cold_repeat: int = 5
    batch_files: int = 200
    batch_jobs: list[int] = field(default_factory=lambda: [1, os.cpu_count() or 1])
    stage_repeat: int = 5
    timeout: float = 600.0  # seconds per process
    heavy_triangles: int = 1_000_000  # meshes above: cold thumbnails at heavy_size only
    heavy_size: int | None = None  # the big meshes' cold size (None: the first of sizes; issue 21: 512)
    heavy_repeat: int | None = None  # cold runs per big-mesh row (None: cold_repeat)
    heavy_warm: bool = True  # False: no warm rows for the big meshes (cold only, as issue 21's targets)
    parts: list[str] = field(default_factory=lambda: list(PARTS))

    @classmethod
    def quick(cls) -> Plan:
        return cls(sizes=[64], meshes=["ico300"], warm_frames=3, warm_rounds=1, cold_repeat=1, batch_files=4,
                   batch_jobs=[1], stage_repeat=1, timeout=120.0)


MESHES: dict[str, tuple[str, int]] = {  # name -> (base, subdivisions)
    "ico300": ("ico", 2), "ico1k": ("ico", 3), "ico100k": ("ico", 6), "ico1m": ("ico", 8),
    "teapot6k": ("teapot", 0), "teapot100k": ("teapot", 2), "teapot1m": ("teapot", 4),
    "ico1m-scan": ("ico", 8), "ico1m-noisy": ("ico", 8),
}
# issue 21's big real meshes: each vertex moved along its normal by Gaussian noise of this many mean
# edge lengths (0.2: a laser/photogrammetry scan; 5: noise far above the edge, every edge a crease)
NOISE: dict[str, float] = {"ico1m-scan": 0.2, "ico1m-noisy": 5.0}
BIG_MESHES = ["ico1m", "ico1m-scan", "ico1m-noisy"]  # `--meshes` for the 1.3 M rows
# (no 5 M rows: the next icosphere, 5,242,880 triangles, is above Facet's default limit of 5 M)


def _teapot() -> tuple[np.ndarray, np.ndarray]:
    from app.mesh import load_builtin  # the runner runs in Facet's venv

    mesh = load_builtin("teapot")
    return np.array(mesh.vertices), np.array(mesh.faces)


def make_mesh(name: str) -> tuple[np.ndarray, np.ndarray]:
    base, level = MESHES[name]
    if base == "ico":
        v, f = common.icosphere(level)
        return (common.displace(v, f, NOISE[name], seed=21), f) if name in NOISE else (v, f)
    v, f = _teapot()
    for _ in range(level):
        v, f = common.subdivide(v, f)
    return v, f


def write_meshes(folder: Path, names: list[str]) -> dict[str, dict[str, Any]]:
    out = {}
    for name in names:
        v, f = make_mesh(name)
        path = folder / f"{name}.stl"
        common.write_stl(path, v, f)
        out[name] = {"path": str(path), "triangles": int(len(f))}
    return out


def write_batch(folder: Path, count: int) -> list[str]:
    """``count`` distinct small files: icospheres (320-5k triangles) and the teapot (6.3k),
    each randomly rotated, so no runner can cache one file's work for the next."""
    folder.mkdir(parents=True, exist_ok=True)
    bases = [common.icosphere(2), common.icosphere(3), common.icosphere(4), _teapot()]
    paths = []
    for i in range(count):
        v, f = bases[i % len(bases)]
        path = folder / f"m{i:04d}.stl"
        common.write_stl(path, v @ common.rotation(i).T, f)
        paths.append(str(path))
    return paths


# ---------------------------------------------------------------------------- processes


@dataclass
class Run:
    rc: int
    wall_s: float
    rss_mb: float
    stdout: str
    stderr: str
    cpu_s: float = 0.0  # user + sys, reaped children included

    def result(self) -> Any:
        lines = [x for x in self.stdout.splitlines() if x.startswith(common.RESULT_MARK)]
        return json.loads(lines[-1][len(common.RESULT_MARK):]) if lines else None

    def error(self) -> str:
        tail = (self.stderr.strip() or self.stdout.strip()).splitlines()[-3:]
        return f"exit {self.rc}: " + " | ".join(tail)[-400:]


GNU_TIME = "/usr/bin/time"


def run_process(cmd: list[str], timeout: float, env: dict[str, str] | None = None) -> Run:
    """Wall time, CPU time and peak RSS of one process; its group is killed past ``timeout``.

    The peak RSS comes from GNU time's %M where /usr/bin/time exists: a child forked from this
    (large) process inherits its high-water mark until exec, so wait4's own ru_maxrss would
    report the runner's size, not the command's."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err, \
            tempfile.NamedTemporaryFile("r", suffix=".rss") as rss:
        gnu_time = os.access(GNU_TIME, os.X_OK)
        argv = [GNU_TIME, "-f", "%M", "-o", rss.name, *cmd] if gnu_time else cmd
        start = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL, env=env,
                                start_new_session=True)
        timer = threading.Timer(timeout, lambda: os.killpg(proc.pid, 9))
        timer.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            timer.cancel()
        wall = time.perf_counter() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        peak = usage.ru_maxrss / 1024.0
        if gnu_time:
            lines = [x.strip() for x in rss.read().splitlines() if x.strip()]
            peak = int(lines[-1]) / 1024.0 if lines and lines[-1].isdigit() else float("nan")
        out.seek(0)
        err.seek(0)
        return Run(proc.returncode, wall, peak, out.read().decode(errors="replace"),
                   err.read().decode(errors="replace"), usage.ru_utime + usage.ru_stime)


def run_parallel(cmds: list[list[str]], timeout: float, env: dict[str, str] | None = None) -> list[Run]:
    results: list[Run | None] = [None] * len(cmds)

    def one(i: int) -> None:
        results[i] = run_process(cmds[i], timeout, env)

    threads = [threading.Thread(target=one, args=(i,)) for i in range(len(cmds))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return [r for r in results if r is not None]


def png_is_blank(path: str) -> bool | None:
    """True when the PNG has one colour only (None when it cannot be read)."""
    try:
        from PIL import Image

        with Image.open(path) as image:
            extrema = image.convert("RGB").getextrema()
        return all(lo == hi for lo, hi in extrema)
    except Exception:
        return None


# ------------------------------------------------------------------------------ runners


class Runner:
    """How one runner is started for each measurement."""

    def __init__(self, name: str, python: str, env: dict[str, str], facet_cli: list[str] | None = None,
                 binary: str | None = None):
        self.name, self.python, self.env = name, python, env
        self.facet_cli, self.binary = facet_cli, binary
        self.kind = "facet" if name in LEADS else name
        self.flags = ["--validate"] if name == VALIDATING_FLOOR else []  # after the script

    def script(self) -> str:
        if self.kind == "facet":
            return str(HERE / "facet_peer.py")
        if self.name in FLOORS:
            return str(REPO / "bench" / "floor.py")
        return str(HERE / SCRIPT_PEERS[self.name])

    def warm_cmd(self, meshes: list[str], sizes: list[int], frames: int) -> list[str] | None:
        if self.name == "stl-thumb":
            return None  # a command-line tool: no in-process frame to time
        return [self.python, self.script(), *self.flags, "warm", "--sizes", ",".join(map(str, sizes)),
                "--frames", str(frames), *[a for m in meshes for a in ("--mesh", m)]]

    def thumb_cmd(self, mesh: str, size: int, out: str) -> list[str]:
        if self.kind == "facet":
            assert self.facet_cli is not None
            return [*self.facet_cli, "render", mesh, "-o", out, "--size", str(size),
                    "--azimuth", str(common.AZIMUTH), "--elevation", str(common.ELEVATION)]
        if self.name == "stl-thumb":
            assert self.binary is not None
            return [self.binary, "-s", str(size), mesh, out]
        return [self.python, self.script(), *self.flags, "thumb", "--mesh", mesh, "--size", str(size),
                "--out", out]

    def batch(self, files: list[str], folder: str, size: int, jobs: int, outdir: Path,
              timeout: float) -> dict[str, Any]:
        """Render every file; the rate is files / wall time of the whole run (start-up included)."""
        if outdir.exists():
            shutil.rmtree(outdir)
        outdir.mkdir(parents=True)
        start = time.perf_counter()
        if self.kind == "facet":
            assert self.facet_cli is not None
            runs = [run_process([*self.facet_cli, "thumbs", folder, "-o", str(outdir), "--size", str(size),
                                 "-j", str(jobs), "--no-progress", "--preset", "none"], timeout, self.env)]
        elif self.name == "stl-thumb":
            assert self.binary is not None
            binary = self.binary
            runs = []
            lock = threading.Lock()
            queue = list(files)

            def worker() -> None:
                while True:
                    with lock:
                        if not queue:
                            return
                        path = queue.pop()
                    run = run_process([binary, "-s", str(size), path,
                                       str(outdir / (Path(path).stem + ".png"))], timeout, self.env)
                    with lock:
                        runs.append(run)

            threads = [threading.Thread(target=worker) for _ in range(jobs)]
            for t in threads:
                t.start()
            for t in threads:
                t.join()
        else:
            lists = []
            for k in range(jobs):
                listing = outdir / f".list{k}"
                listing.write_text("\n".join(files[k::jobs]) + "\n")
                lists.append([self.python, self.script(), *self.flags, "batch", "--list", str(listing),
                              "--size", str(size), "--outdir", str(outdir)])
            runs = run_parallel(lists, timeout, self.env)
        wall = time.perf_counter() - start
        written = len(list(outdir.glob("*.png")))
        failed = [r for r in runs if r.rc != 0]
        row: dict[str, Any] = {"jobs": jobs, "files": len(files), "written": written, "wall_s": wall,
                               "thumbs_per_s": written / wall if wall > 0 else None,
                               "peak_rss_mb": max((r.rss_mb for r in runs), default=None),
                               "cpu_s": sum(r.cpu_s for r in runs)}
        if failed:
            row["error"] = failed[0].error()
        if written < len(files):
            row["thumbs_per_s"] = None
            row.setdefault("error", f"{written} of {len(files)} PNGs written")
        return row


def find_runners(names: list[str], bench_python: str, log: Callable[[str], None],
                 patched_tree: str | None = None) -> dict[str, Runner]:
    env = dict(os.environ)
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    env.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    facet_bin = Path(sys.executable).parent / "facet"
    facet_cli = [str(facet_bin)] if facet_bin.exists() else [sys.executable, "-m", "app.cli"]
    found: dict[str, Runner] = {}
    for name in names:
        if name in ("facet", *FLOORS):
            found[name] = Runner(name, sys.executable, env, facet_cli=facet_cli)
        elif name == "facet-patched":
            if not patched_tree:
                continue  # only with a patched worktree (bench/patches/README.md)
            tree = Path(patched_tree).resolve()
            for package, folder in (("glsl", "shaders"), ("mesh_data", "meshes")):
                link = tree / "app" / package  # else the editable install serves main's shaders
                if not link.exists():
                    link.symlink_to(f"../{folder}")
            patched_env = dict(env, PYTHONPATH=str(tree))
            found[name] = Runner(name, sys.executable, patched_env, facet_cli=facet_cli)
        elif name == "stl-thumb":
            local = REPO / "bench" / ".tools" / "stl-thumb" / "bin" / "stl-thumb"
            binary = str(local) if local.exists() else shutil.which("stl-thumb")
            if binary is None:
                log(f"skipped stl-thumb: not installed ({STL_THUMB_HINT})")
            else:
                found[name] = Runner(name, "", env, binary=binary)
        elif name in SCRIPT_PEERS:
            if not Path(bench_python).exists():
                log(f"skipped {name}: no bench venv at {bench_python} ({INSTALL_HINT})")
                continue
            probe = run_process([bench_python, "-c", IMPORTS[name]], 120, env)
            if probe.rc != 0:
                log(f"skipped {name}: cannot be imported in the bench venv ({probe.error()}; {INSTALL_HINT})")
            else:
                found[name] = Runner(name, bench_python, env)
        else:
            log(f"skipped {name}: unknown peer (known: {', '.join(RUNNERS)})")
    return found


# ---------------------------------------------------------------------------- the run


def _warm_rows(plan: Plan, runners: dict[str, Runner], meshes: dict[str, dict[str, Any]],
               log: Callable[[str], None], note: Callable[[str], None]) -> list[dict[str, Any]]:
    """Warm frames: a process per runner and round, the runners in turn; a row's value is the median
    of its rounds' medians (each round's median is kept in ``rounds``): wall time as ``warm_ms``, the
    process's CPU time per frame (llvmpipe's threads included) as ``warm_cpu_ms``."""
    taken: dict[tuple[str, str, int], list[dict[str, Any]]] = {}
    failed: set[str] = set()
    for round_ in range(plan.warm_rounds):
        for name, runner in runners.items():
            warm = [m["path"] for m in meshes.values() if plan.heavy_warm
                    or m["triangles"] <= plan.heavy_triangles]
            cmd = runner.warm_cmd(warm, plan.sizes, plan.warm_frames) if warm else None
            if cmd is None or name in failed:
                continue
            log(f"warm: {name} (round {round_ + 1} of {plan.warm_rounds})")
            run = run_process(cmd, plan.timeout, runner.env)
            result = run.result()
            if run.rc != 0 or result is None:
                note(f"{name} warm failed: {run.error()}")
                failed.add(name)
                continue
            for r in result["warm"]:
                taken.setdefault((name, r["mesh"], r["size"]), []).append(r)
    rows = []
    for (name, mesh, size), results in taken.items():
        values = sorted(r["ms"] for r in results)
        middle = min(results, key=lambda r: abs(r["ms"] - statistics.median(values)))
        extra = {k: v for k, v in middle.items() if k.endswith("_ms") and k not in ("ms", "ms_p90")}
        rows.append({"metric": "warm_ms", "runner": name, "mesh": mesh, "size": size,
                     "value": statistics.median(values), "p90": middle["ms_p90"],
                     "frames": middle["frames"], "rounds": [r["ms"] for r in results], **extra})
        cpu = [r["cpu_ms"] for r in results if "cpu_ms" in r]
        if cpu:  # the process's CPU time per frame, llvmpipe's threads included: steady on a busy machine
            rows.append({"metric": "warm_cpu_ms", "runner": name, "mesh": mesh, "size": size,
                         "value": statistics.median(cpu), "frames": middle["frames"], "rounds": cpu})
    return rows


def measure(plan: Plan, runners: dict[str, Runner], workdir: Path,
            log: Callable[[str], None]) -> dict[str, Any]:
    meshes = write_meshes(workdir, plan.meshes)
    batch_dir = workdir / "batch"
    batch_files = write_batch(batch_dir, plan.batch_files)
    rows: list[dict[str, Any]] = []
    notes: list[str] = []

    def note(text: str) -> None:
        notes.append(text)
        log(text)

    if "warm" in plan.parts:
        rows.extend(_warm_rows(plan, runners, meshes, log, note))
    for mesh_name, mesh in meshes.items() if "cold" in plan.parts else []:  # cold: a process each
        heavy = mesh["triangles"] > plan.heavy_triangles
        sizes = [plan.heavy_size or plan.sizes[0]] if heavy else plan.sizes
        repeat = (plan.heavy_repeat or plan.cold_repeat) if heavy else plan.cold_repeat
        for size in sizes:
            for name, runner in runners.items():
                log(f"cold: {name} {mesh_name} {size}")
                out = str(workdir / f"cold-{name}-{mesh_name}-{size}.png")
                runs = []
                for _ in range(repeat):
                    Path(out).unlink(missing_ok=True)
                    cmd = runner.thumb_cmd(mesh["path"], size, out)
                    runs.append(run_process(cmd, plan.timeout, runner.env))
                    if runs[-1].rc != 0 or not Path(out).exists():
                        break
                ok = [r for r in runs if r.rc == 0] if Path(out).exists() else []
                if len(ok) < len(runs) or not ok:
                    why = runs[-1].error() if runs[-1].rc else "no PNG written"
                    note(f"{name} cold {mesh_name} {size}: {why}")
                    continue
                blank = png_is_blank(out)
                if blank:
                    note(f"{name} cold {mesh_name} {size}: writes empty PNGs (one colour) headless")
                base = {"runner": name, "mesh": mesh_name, "size": size, "repeat": len(ok), "blank": blank}
                wall = statistics.median(r.wall_s for r in ok) * 1e3
                rows.append({"metric": "cold_ms", **base, "value": wall})
                cpu = statistics.median(r.cpu_s for r in ok) * 1e3
                rows.append({"metric": "cold_cpu_ms", **base, "value": cpu})
                rss = statistics.median(r.rss_mb for r in ok)
                rows.append({"metric": "cold_rss_mb", **base, "value": rss})
    for size in plan.sizes if "batch" in plan.parts else []:
        for jobs in plan.batch_jobs:
            for name, runner in runners.items():
                log(f"batch: {name} {size} jobs={jobs}")
                outdir = workdir / f"out-{name}"
                row = runner.batch(batch_files, str(batch_dir), size, jobs, outdir, plan.timeout)
                if row.get("error"):
                    note(f"{name} batch {size} jobs={jobs}: {row['error']}")
                if row["thumbs_per_s"] is not None:
                    rows.append({"metric": f"batch_j{jobs}_per_s", "runner": name, "mesh": "mixed",
                                 "size": size, "value": row["thumbs_per_s"], **row})
    stages = None
    stages: dict[str, Any] = {}
    for lead in [n for n in LEADS if n in runners and "floor" in runners and "stages" in plan.parts]:
        log(f"stages: floor vs {lead}")
        cmd = [sys.executable, runners["floor"].script(), "stages", "--facet",
               "--repeat", str(plan.stage_repeat), "--sizes", ",".join(map(str, plan.sizes)),
               *[a for m in meshes.values() for a in ("--mesh", m["path"])]]
        run = run_process(cmd, plan.timeout * 2, runners[lead].env)
        stages[lead] = run.result()
        if run.rc != 0 or stages[lead] is None:
            note(f"stages ({lead}) failed: {run.error()}")
    return {"rows": rows, "notes": notes, "stages": stages,
            "meshes": {k: v["triangles"] for k, v in meshes.items()}, "batch_files": len(batch_files)}


def machine(facet_cli: list[str], env: dict[str, str]) -> dict[str, Any]:
    info: dict[str, Any] = {"cores": os.cpu_count()}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
        info["load_average"] = list(os.getloadavg())
    except OSError:
        pass
    run = run_process([*facet_cli, "info", "--json"], 120, env)
    if run.rc == 0:
        gl = json.loads(run.stdout)
        info.update({"gl_backend": gl.get("backend"), "gl_renderer": gl.get("renderer"),
                     "gl_version": gl.get("version")})
    info["date"] = time.strftime("%Y-%m-%d %H:%M:%S %z")
    return info


# ------------------------------------------------------------------------------- output

LABELS = {"warm_ms": "warm frame ms", "warm_cpu_ms": "warm frame CPU ms",
          "cold_ms": "cold thumb ms", "cold_cpu_ms": "cold thumb CPU ms",
          "cold_rss_mb": "cold peak RSS MB"}


def table(document: dict[str, Any], lead: str = "facet") -> str:
    """One row per (metric, mesh, size): the lead's value and each peer's (the floor included),
    then lead/peer for each peer."""
    rows = [r for r in document["rows"] if r["runner"] == lead or r["runner"] not in LEADS]
    names = [n for n in RUNNERS if any(r["runner"] == n for r in rows)]
    peers = [n for n in names if n != lead]
    keys: list[tuple[str, str, int]] = []
    for r in rows:
        key = (r["metric"], r["mesh"], r["size"])
        if key not in keys:
            keys.append(key)
    value = {(r["metric"], r["mesh"], r["size"], r["runner"]): r["value"] for r in rows}
    header = ["metric", "mesh", "size", *names, *[f"{lead}/{p}" for p in peers]]
    cells = [header]
    for metric, mesh, size in keys:
        line = [LABELS.get(metric, metric.replace("batch_j", "batch thumbs/s -j").replace("_per_s", "")),
                mesh, str(size)]
        line += [_fmt(value.get((metric, mesh, size, n))) for n in names]
        facet = value.get((metric, mesh, size, lead))
        for p in peers:
            other = value.get((metric, mesh, size, p))
            line.append(f"{facet / other:.2f}" if facet is not None and other else "-")
        cells.append(line)
    widths = [max(len(c[i]) for c in cells) for i in range(len(header))]
    out = ["  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                     for i, (c, w) in enumerate(zip(line, widths, strict=True))) for line in cells]
    out.insert(1, "  ".join("-" * w for w in widths))
    out.append(f"{lead}/peer: < 1 means Facet is faster for ms (and lighter for MB); > 1 means Facet "
               "is faster for thumbs/s.")
    return "\n".join(out)


def _fmt(v: float | None) -> str:
    if v is None:
        return "-"
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.1f}" if abs(v) >= 10 else f"{v:.2f}"


def run_all(plan: Plan, names: list[str], out_dir: Path, bench_python: str,
            log: Callable[[str], None] = print, keep: bool = False,
            patched_tree: str | None = None) -> dict[str, Any]:
    runners = find_runners(names, bench_python, log, patched_tree)
    skipped = [n for n in names if n not in runners and not (n == "facet-patched" and not patched_tree)]
    facet_cli = runners["facet"].facet_cli if "facet" in runners else [sys.executable, "-m", "app.cli"]
    env = next(iter(runners.values())).env if runners else dict(os.environ)
    workdir = Path(tempfile.mkdtemp(prefix="facet-peers-"))
    try:
        document: dict[str, Any] = {"machine": machine(facet_cli or [], env), "plan": asdict(plan),
                                    "runners": list(runners), "skipped": skipped}
        document.update(measure(plan, runners, workdir, log))
    finally:
        if not keep:
            shutil.rmtree(workdir, ignore_errors=True)
    document["machine"]["load_average_end"] = list(os.getloadavg())
    out_dir.mkdir(parents=True, exist_ok=True)
    document["table"] = table(document)
    document["acceptance"] = acceptance.ratios(document)
    document["acceptance_text"] = acceptance.report(document["acceptance"])
    text = document["table"] + "\n\n" + document["acceptance_text"] + "\n"
    if "facet-patched" in runners:
        document["table_patched"] = table(document, "facet-patched")
        text += "\nwith bench/patches applied:\n" + document["table_patched"] + "\n"
    (out_dir / "peers.json").write_text(json.dumps(document, indent=1))
    (out_dir / "peers.txt").write_text(text)
    return document


if __name__ == "__main__":
    import argparse

    p = argparse.ArgumentParser(description="Facet against its peers (see docs/performance.md)")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--peers", default=",".join(RUNNERS))
    p.add_argument("--out", default="bench/results")
    p.add_argument("--bench-python", default=str(REPO / "bench" / ".venv" / "bin" / "python"))
    p.add_argument("--patched-tree", help="a worktree with bench/patches applied: adds facet-patched")
    a = p.parse_args()
    doc = run_all(Plan.quick() if a.quick else Plan(), a.peers.split(","), Path(a.out), a.bench_python,
                  patched_tree=a.patched_tree)
    print(doc["table"])
    print(doc["acceptance_text"])
    if "table_patched" in doc:
        print(doc["table_patched"])
