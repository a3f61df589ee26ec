"""Replays mesh files through ``app.meshes.load_mesh`` in this (fresh) process and prints one JSON
line per file: status, message, wall and CPU seconds, peak extra resident memory, and what the
loader tried to open or connect to (``app.sandbox``: an audit hook; only the input file itself may
be opened).

Memory: before each file the kernel's peak-RSS mark is reset (``/proc/self/clear_refs`` = 5), so
``VmHWM`` after the load minus ``VmRSS`` before it is the file's own peak, numpy/C allocations
included. Every format's parser is warmed up first (lazy imports, caches), so the figures are those
of a long-running worker.

    python tests/hostile/replay.py FILE...      # or with no arguments: the committed corpus
"""

from __future__ import annotations

import json
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.mesh import (  # noqa: E402
    MeshError,
    load_mesh,
    sandbox,  # noqa: E402
)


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


def warm_up() -> None:
    import trimesh

    mesh = trimesh.creation.icosphere(1)
    for kind in ("stl", "obj", "ply", "off", "glb"):
        data = mesh.export(file_type=kind)
        load_mesh(data.encode() if isinstance(data, str) else data, kind)
    load_mesh(trimesh.Scene(mesh).export(file_type="gltf", embed_buffers=True)["model.gltf"], "gltf")


def replay(path: Path, max_triangles: int) -> dict[str, object]:
    resettable = _reset_peak()
    rss_before = _status_kib("VmRSS")
    cpu0, wall0 = time.process_time(), time.perf_counter()
    status, message = 200, ""
    with sandbox.guard(allow=(path,)) as guard:
        try:
            load_mesh(path, max_triangles=max_triangles)
        except MeshError as exc:
            status, message = exc.status, exc.message
        except Exception as exc:  # anything else is a bug the test reports
            status, message = 0, f"{type(exc).__name__}: {exc}"[:300]
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    peak = _status_kib("VmHWM") if resettable else 0
    return {
        "file": path.name,
        "status": status,
        "message": message,
        "wall_s": round(wall, 4),
        "cpu_s": round(cpu, 4),
        "extra_rss_mib": round(max(0, peak - rss_before) / 1024, 2) if resettable else None,
        "violations": guard.violations,
    }


def main(argv: list[str]) -> int:
    max_triangles = 5_000_000
    if argv[:1] == ["--max-triangles"]:
        max_triangles, argv = int(argv[1]), argv[2:]
    here = Path(__file__).resolve().parent
    paths = [Path(a) for a in argv] or [here / n for n, e in json.loads(
        (here / "expected.json").read_text()).items() if not e["generated"]]
    warm_up()
    for path in paths:
        print(json.dumps(replay(path, max_triangles)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
