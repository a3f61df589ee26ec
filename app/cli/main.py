"""The ``facet`` command line: render, info, schema, meshes here; serve, thumbs and bench in their
own modules, imported only when one of them is asked for (they import much more: FastAPI, Ray,
tqdm, every benchmark).

Bad input exits with status 2 and one line on stderr (no traceback, no partial output file); a
failure of the machine (no GL, a render error) exits with status 1.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from app.cli.flags import add_render_flags, mesh_from_arg, scene_from_args
from app.common.errors import FacetError
from app.common.files import write_atomic
from app.gpu import BACKENDS, GLRenderer, GLUnavailable
from app.gpu.context import internals_report as gl_internals
from app.mesh import builtin_info
from app.mesh.load import internals_report as mesh_internals
from app.pipeline import render_png
from app.scene import Scene
from app.settings import FORMATS_SHOWN

EXIT_BAD_INPUT = 2
EXIT_FAILURE = 1


def _fail(message: str, status: int = EXIT_BAD_INPUT) -> int:
    print(f"facet: error: {message}", file=sys.stderr)
    return status


def cmd_render(args: argparse.Namespace) -> int:
    scene = scene_from_args(args)
    mesh = mesh_from_arg(args.mesh)
    renderer = GLRenderer(backend=args.backend)
    result = render_png(renderer, scene, mesh)
    write_atomic(args.output, result.png)
    if args.verbose:
        times = ", ".join(f"{k} {v * 1000:.1f} ms" for k, v in result.timings.items())
        size = f"{result.width}x{result.height}"
        print(f"{args.output}: {size} {result.variant} {result.precision} samples={result.samples}; {times}")
        print(f"shading: {result.shading} ({result.reason})")
    return 0


def _print_mesh(args: argparse.Namespace) -> int:
    info = mesh_from_arg(args.mesh).describe()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    print(f"{info['name']}: {info['triangles']} triangles, {info['vertices']} vertices, "
          f"{'closed' if info['closed'] else 'open'}, sha256 {info['hash']}")
    if not info["parts"]:
        print("parts: none in the file (the scene's material is used)")
    for part in info["parts"]:
        given = ", ".join(
            f"{k} {v}" for k, v in part.items() if k not in ("name", "triangles") and v not in (None, False)
        )
        print(f"part {part['name']!r}: {part['triangles']} triangles; {given or 'no material values'}")
    for note in info["notes"]:
        print(f"note: {note}")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    if args.mesh:
        return _print_mesh(args)
    info = GLRenderer(backend=args.backend).info()
    missing = gl_internals() + mesh_internals()
    info["internals"] = "ok" if not missing else "missing (degraded, see SECURITY.md): " + ", ".join(missing)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
    else:
        for key, value in info.items():
            print(f"{key:30s} {value}")
    return 0


def cmd_schema(args: argparse.Namespace) -> int:
    print(json.dumps(Scene.model_json_schema(), indent=2))
    return 0


def cmd_meshes(args: argparse.Namespace) -> int:
    for item in builtin_info():
        print(f"{item['name']:12s} {item['triangles']:>8d} triangles  {item['description']}")
    return 0


CORE_COMMANDS = ("render", "info", "schema", "meshes")
EXTENSIONS = {"serve": "app.cli.serve", "thumbs": "app.cli.thumbs", "bench": "app.cli.bench"}


def make_parser(extensions: bool | str = True) -> argparse.ArgumentParser:
    """All sub-commands; ``extensions``: False leaves out serve/thumbs/bench, whose modules import
    much more (FastAPI, Ray's driver, every benchmark) than a single ``facet render`` needs; a name
    adds just that one."""
    parser = argparse.ArgumentParser(prog="facet", description="Headless Phong-model mesh renderer")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("render", help="render a mesh file or built-in to a PNG")
    p.add_argument("mesh", help=f"mesh file ({FORMATS_SHOWN}) or built-in name")
    p.add_argument("-o", "--output", required=True, help="output PNG path (written atomically)")
    p.add_argument("-v", "--verbose", action="store_true")
    add_render_flags(p)
    p.set_defaults(func=cmd_render)
    p = sub.add_parser("info", help="GL backend, renderer, version and limits; or a mesh file's parts")
    p.add_argument("mesh", nargs="?", help="a mesh file or built-in: its counts, parts and materials")
    p.add_argument("--backend", choices=list(BACKENDS))
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("schema", help="print the scene JSON schema")
    p.set_defaults(func=cmd_schema)
    p = sub.add_parser("meshes", help="list the built-in meshes")
    p.set_defaults(func=cmd_meshes)
    names = [extensions] if isinstance(extensions, str) else list(EXTENSIONS) if extensions else []
    for register in _extensions(names):
        register(sub)
    return parser


def _extensions(names: list[str]) -> list:
    """Sub-commands that live in their own modules (serve, thumbs, bench), imported here only when
    the command line asks for one of them (all of them for help or an unknown command)."""
    found = []
    for module_name in (EXTENSIONS[name] for name in names):
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue
        found.append(module.register)
    return found


def main(argv: list[str] | None = None) -> int:
    words = sys.argv[1:] if argv is None else argv
    first = words[0] if words else ""
    wanted: bool | str = first if first in EXTENSIONS else first not in CORE_COMMANDS
    args = make_parser(extensions=wanted).parse_args(words)
    try:
        return int(args.func(args))
    except FacetError as exc:
        return _fail(exc.message, EXIT_BAD_INPUT if exc.status < 500 else EXIT_FAILURE)
    except GLUnavailable as exc:
        return _fail(str(exc), EXIT_FAILURE)
    except OSError as exc:
        return _fail(f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc))
    except KeyboardInterrupt:
        return 130
