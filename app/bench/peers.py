"""``facet bench peers``: Facet against pyrender, VTK, f3d and stl-thumb, and the moderngl floors
(plain, and validating its scene with a pydantic model of the size of Facet's: ``floor-validate``,
the floor issue 21's acceptance ratios are computed against), side by side in one run (see
docs/performance.md).

The peers live in the source tree's ``bench/peers/`` and run in the bench venv
(``bench/.venv``: ``python3 -m venv bench/.venv && bench/.venv/bin/pip install -r
bench/peers/requirements.txt``) as subprocesses, so Facet itself depends on none of them; a peer
that is not installed is skipped with a message (then only Facet and the floor appear).
Writes ``peers.json`` (every measurement, the machine, the plan) and ``peers.txt`` (the table).
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from app.common.errors import UsageError

PEERS_DIR = Path(__file__).resolve().parents[2] / "bench" / "peers"
COUNTS = ("batch_files", "warm_rounds", "warm_frames", "cold_repeat", "heavy_size", "heavy_repeat")
DEFAULT_PEERS = "facet,floor,floor-validate,pyrender,vtk,f3d,stl-thumb"


def load_runner(folder: Path = PEERS_DIR) -> ModuleType:
    """bench/peers/runner.py of the source tree (it is not part of the installed package)."""
    path = folder / "runner.py"
    if not path.is_file():
        raise UsageError(f"facet bench peers needs the source tree: {path} is missing")
    spec = importlib.util.spec_from_file_location("facet_bench_peers_runner", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def run(args: argparse.Namespace) -> int:
    runner = load_runner()
    plan = runner.Plan.quick() if args.quick else runner.Plan()
    if args.sizes:
        plan.sizes = [int(s) for s in args.sizes.split(",")]
    if args.meshes:
        plan.meshes = args.meshes.split(",")
    for name in COUNTS:  # the plan's integers the command line sets
        if getattr(args, name):
            setattr(plan, name, getattr(args, name))
    if args.no_heavy_warm:
        plan.heavy_warm = False
    if args.parts:
        plan.parts = args.parts.split(",")
    names = [n.strip() for n in args.peers.split(",") if n.strip()]
    bench_python = args.bench_python or str(PEERS_DIR.parent / ".venv" / "bin" / "python")

    def log(text: str) -> None:
        print(f"facet bench peers: {text}", file=sys.stderr, flush=True)

    if args.patched_tree and "facet-patched" not in names:
        names.insert(1, "facet-patched")
    document: dict[str, Any] = runner.run_all(
        plan, names, Path(args.out), bench_python, log, patched_tree=args.patched_tree
    )
    machine = document["machine"]
    print(
        f"machine: {machine.get('cpu')} ({machine.get('cores')} cores), GL {machine.get('gl_renderer')}"
        f" via {machine.get('gl_backend')}; load average at start {machine.get('load_average')}"
    )
    for name in document["skipped"]:
        print(f"skipped: {name}")
    print(document["table"])
    print(document["acceptance_text"])
    if "table_patched" in document:
        print("with bench/patches applied:")
        print(document["table_patched"])
    for note in document["notes"]:
        print(f"note: {note}")
    print(f"wrote {Path(args.out) / 'peers.json'} and {Path(args.out) / 'peers.txt'}")
    return 0


def register(kinds: Any) -> None:
    parser = kinds.add_parser(
        "peers",
        help="Facet against pyrender, VTK, f3d, stl-thumb and a bare moderngl floor, side by side",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--quick", action="store_true", help="tiny sizes, one mesh, few frames (a smoke test, about a minute)"
    )
    parser.add_argument("--peers", default=DEFAULT_PEERS, help="comma-separated (default %(default)s)")
    parser.add_argument("--out", default="bench/results", help="folder for peers.json/peers.txt")
    parser.add_argument("--sizes", help="comma-separated image sides (default 256,1024)")
    parser.add_argument("--meshes", help="comma-separated generated meshes (default: the six small and 1 M "
                        "ones; issue 21's big ones: ico1m-scan, ico1m-noisy)")
    parser.add_argument("--batch-files", type=int, help="files in the batch (default 200)")
    parser.add_argument("--warm-rounds", type=int,
                        help="warm frames: rounds of every runner in turn, the median kept (default 3)")
    parser.add_argument("--warm-frames", type=int, help="warm frames per runner, mesh and size (default 20)")
    parser.add_argument("--cold-repeat", type=int, help="cold thumbnails per runner and row, the median kept "
                        "(default 5)")
    parser.add_argument("--heavy-size", type=int, help="cold size of the meshes above 1 M triangles "
                        "(default: the first of --sizes; issue 21's targets: 512)")
    parser.add_argument("--heavy-repeat", type=int, help="cold runs per big-mesh row (default --cold-repeat)")
    parser.add_argument("--no-heavy-warm", action="store_true", help="no warm frames of the big meshes")
    parser.add_argument("--parts", help="comma-separated subset of warm,cold,batch,stages (default all)")
    parser.add_argument("--bench-python", help="the peers' interpreter (default bench/.venv/bin/python)")
    parser.add_argument(
        "--patched-tree",
        metavar="DIR",
        help="a worktree with bench/patches applied: adds a facet-patched runner",
    )
    parser.set_defaults(func=run)
