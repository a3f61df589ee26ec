"""Replays mesh files through ``app.meshes.load_mesh`` in this (fresh) process and prints one JSON
line per file: status, message, wall and CPU seconds, peak extra resident memory, and what the
loader tried to open or connect to (``app.sandbox``: an audit hook; only the input file itself may
be opened).

Memory: before each file the kernel's peak-RSS mark is reset (``/proc/self/clear_refs`` = 5), so
``VmHWM`` after the load minus ``VmRSS`` before it is the file's own peak, numpy/C allocations
included. Every format's parser is warmed up first on the project's sample files (lazy imports,
caches), so the figures are those of a long-running worker.

Calibration, measured here, in this process, so the test's bounds hold on any machine (their
margins: tests/service/test_hostile.py): ``reference_cpu_s``, the CPU time of loading the small
legal sample of the file's format (app/mesh/samples.py; the least of REPEATS), and ``read_cpu_s``,
the CPU time of reading the file into fresh memory (an anonymous mmap, so its page faults count as
they do for the loader's own first read; the least of REPEATS): what a loader given a path cannot
avoid, a memory-speed pass whose cost grows with the file's size.

    python tests/hostile/replay.py FILE...      # or with no arguments: the committed corpus
"""

from __future__ import annotations

import io
import json
import mmap
import re
import sys
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.mesh import (  # noqa: E402
    MeshError,
    load_mesh,
    sandbox,  # noqa: E402
)
from app.mesh.samples import sample_bytes  # noqa: E402
from app.settings import FORMATS  # noqa: E402


def _status_kib(field: str) -> int:
    text = Path("/proc/self/status").read_text()
    match = re.search(rf"^{field}:\s+(\d+) kB", text, re.M)
    return int(match.group(1)) if match else 0


def _reset_peak() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


REPEATS = 5


def least_cpu_s(work: Callable[[], object], repeats: int = REPEATS) -> float:
    """The least CPU time (s) of ``repeats`` runs of ``work``: the least is the least disturbed."""
    best = float("inf")
    for _ in range(repeats):
        cpu0 = time.process_time()
        work()
        best = min(best, time.process_time() - cpu0)
    return best


def read_fresh(path: Path) -> None:
    """Read the file into freshly mapped pages (never reused heap memory)."""
    size = path.stat().st_size
    with path.open("rb", buffering=0) as file, mmap.mmap(-1, max(size, 1)) as buffer:
        file.readinto(buffer)


def warm_up() -> dict[str, float]:
    """Load every format's sample (the worker's own warm-up) and return the calibration: format ->
    the CPU seconds of loading its sample once."""
    def load(kind: str) -> Callable[[], object]:
        data, siblings = sample_bytes(kind)
        return lambda: load_mesh(data, kind, siblings=siblings)
    reference = {kind: least_cpu_s(load(kind)) for kind in FORMATS}
    archive = _zipped_sample()  # an archive's reference: the OBJ sample and its MTL in a zip
    reference["zip"] = least_cpu_s(lambda: load_mesh(archive, "zip"))
    return reference


def _zipped_sample() -> bytes:
    data, siblings = sample_bytes("obj")
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("tetra.obj", data)
        for name, blob in (siblings or {}).items():
            archive.writestr(name, blob)
    return buffer.getvalue()


def refuse(path: Path, max_triangles: int) -> tuple[int, str, list]:
    """Load ``path`` under the sandbox guard: (status, message, what the guard blocked)."""
    status, message = 200, ""
    with sandbox.guard(allow=(path,)) as guard:
        try:
            load_mesh(path, max_triangles=max_triangles)
        except MeshError as exc:
            status, message = exc.status, exc.message
        except Exception as exc:  # anything else is a bug the test reports
            status, message = 0, f"{type(exc).__name__}: {exc}"[:300]
    return status, message, guard.violations


def replay(path: Path, max_triangles: int, reference_cpu_s: float) -> dict[str, object]:
    """The first load's status, wall time and peak memory; CPU time, the least of the first and
    REPEATS - 1 more (a scheduling spike on a shared machine is not the loader's cost)."""
    resettable = _reset_peak()
    rss_before = _status_kib("VmRSS")
    cpu0, wall0 = time.process_time(), time.perf_counter()
    status, message, violations = refuse(path, max_triangles)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    peak = _status_kib("VmHWM") if resettable else 0
    # after the first load, which they would give a warmer heap and a higher RSS baseline
    least_cpu = min(cpu, least_cpu_s(lambda: refuse(path, max_triangles), REPEATS - 1))
    read_cpu_s = least_cpu_s(lambda: read_fresh(path))
    return {
        "file": path.name,
        "status": status,
        "message": message,
        "wall_s": round(wall, 6),
        "first_cpu_s": round(cpu, 6),
        "cpu_s": round(least_cpu, 6),
        "extra_rss_mib": round(max(0, peak - rss_before) / 1024, 2) if resettable else None,
        "size_mib": round(path.stat().st_size / 2**20, 3),
        "read_cpu_s": round(read_cpu_s, 6),
        "reference_cpu_s": round(reference_cpu_s, 6),
        "violations": violations,
    }


def main(argv: list[str]) -> int:
    max_triangles = 5_000_000
    if argv[:1] == ["--max-triangles"]:
        max_triangles, argv = int(argv[1]), argv[2:]
    here = Path(__file__).resolve().parent
    paths = [Path(a) for a in argv] or [here / n for n, e in json.loads(
        (here / "expected.json").read_text()).items() if not e["generated"]]
    reference = warm_up()
    for path in paths:
        kind = path.suffix.lstrip(".").lower()
        print(json.dumps(replay(path, max_triangles, reference[kind])), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
