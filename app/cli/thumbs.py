"""``facet thumbs SRC... -o OUTDIR``: batch thumbnails (see app.batch and docs/batch.md).

Exit status: 0 all done, 1 some file failed (each is in the manifest with its reason, and
listed on stderr), 2 bad usage (nothing is rendered).
"""

from __future__ import annotations

import argparse
import sys

from app.batch import thumbnails
from app.cli.flags import add_render_flags, scene_from_args
from app.common.errors import UsageError
from app.scene import build_scene
from app.settings import BATCH_FILE_TIMEOUT_S, IMAGE_FORMATS, MAX_TRIANGLES

MAX_LISTED_FAILURES = 20


def cmd_thumbs(args: argparse.Namespace) -> int:
    scene = scene_from_args(args, default_preset="studio")
    if args.format is not None:
        scene = build_scene(scene, format=args.format)
    if args.jobs < 1:
        raise UsageError("--jobs must be at least 1")
    if not args.sources and args.from_list is None:
        raise UsageError("give SRC (files or folders) or --from-list FILE")
    summary = thumbnails(
        args.sources,
        args.outdir,
        scene=scene,
        jobs=args.jobs,
        views=args.views or ["iso"],
        manifest=args.manifest,
        engine=args.engine,
        address=args.address,
        progress=args.progress,
        include=args.include,
        exclude=args.exclude,
        max_triangles=args.max_triangles,
        timeout=args.timeout,
        backend=args.backend,
        gpus_per_actor=args.ray_gpus_per_actor,
        chunk_files=args.chunk,
        from_list=args.from_list,
    )
    for failure in summary.failures[:MAX_LISTED_FAILURES]:
        print(f"facet thumbs: failed: {failure.source} [{failure.view}]: {failure.reason}", file=sys.stderr)
    if len(summary.failures) > MAX_LISTED_FAILURES:
        print(f"facet thumbs: ... and {len(summary.failures) - MAX_LISTED_FAILURES} more failures "
              f"(see {summary.manifest})", file=sys.stderr)
    print(f"facet thumbs: {summary.line()}")
    return 0 if summary.ok else 1


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "thumbs",
        help="batch thumbnails of mesh files and folders (resumable, atomic, local or Ray)",
        description="Render a thumbnail per view of every STL/OBJ/PLY/OFF/GLB/glTF file under SRC.",
    )
    p.add_argument("sources", nargs="*", metavar="SRC", help="mesh files or folders (walked recursively)")
    p.add_argument("--from-list", metavar="FILE",
                   help="also render the files FILE names, one path a line (relative to FILE's folder)")
    p.add_argument("-o", "--outdir", required=True, help="output folder (mirrors the source folders)")
    p.add_argument("--views", action="append",
                   help="iso|front|top|side|scene|turntable:N, comma-separated or repeated (default iso)")
    p.add_argument("-j", "--jobs", type=int, default=1, help="worker processes or Ray actors (default 1)")
    p.add_argument("--format", choices=list(IMAGE_FORMATS),
                   help="image format of the thumbnails (default: the scene's output.format, else png)")
    p.add_argument("--manifest", help="JSONL manifest path (default OUTDIR/manifest.jsonl)")
    p.add_argument("--include", action="append", default=[], metavar="GLOB",
                   help="only files matching (name, or relative path if it has a /); repeatable")
    p.add_argument("--exclude", action="append", default=[], metavar="GLOB",
                   help="leave out files and folders matching; repeatable")
    p.add_argument("--max-triangles", type=int, default=MAX_TRIANGLES,
                   help=f"larger meshes fail (default {MAX_TRIANGLES:g})")
    p.add_argument("--timeout", type=float, default=BATCH_FILE_TIMEOUT_S,
                   help=f"seconds a file may take (default {BATCH_FILE_TIMEOUT_S:g})")
    p.add_argument("--engine", choices=["local", "ray"], default="local")
    p.add_argument("--address", help="Ray: ray://HOST:10001, auto (a running cluster) or local")
    p.add_argument("--ray-gpus-per-actor", type=float, default=0.0, metavar="N",
                   help="Ray: num_gpus per actor")
    p.add_argument("--chunk", type=int, default=8, help="Ray: files per task (default 8)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: only when stderr is a terminal)")
    add_render_flags(p)
    p.set_defaults(func=cmd_thumbs)
