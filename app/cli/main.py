"""The ``facet`` command line: render, info, schema, meshes (serve, thumbs and bench join later).

Bad input exits with status 2 and one line on stderr (no traceback, no partial output file).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from app.scene.contract import Scene

EXIT_BAD_INPUT = 2


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


def _fail(message: str) -> int:
    print(f"facet: error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _validation_message(exc: ValidationError) -> str:
    parts = []
    for error in exc.errors():
        where = ".".join(str(p) for p in error["loc"]) or "scene"
        parts.append(f"{where}: {error['msg']}")
    return "; ".join(parts)


def _floats(text: str, count: int, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as exc:
        raise CliError(f"{what}: expected {count} comma-separated numbers, got {text!r}") from exc
    if len(values) != count:
        raise CliError(f"{what}: expected {count} comma-separated numbers, got {text!r}")
    return values


def parse_light(text: str) -> dict[str, Any]:
    """``dir:x,y,z[:r,g,b]`` or ``point:x,y,z[:r,g,b[:c1,c2,c3]]``."""
    kind, _, rest = text.partition(":")
    fields = rest.split(":") if rest else []
    if kind in ("dir", "directional") and 1 <= len(fields) <= 2:
        light: dict[str, Any] = {
            "type": "directional",
            "direction": _floats(fields[0], 3, "--light direction"),
        }
    elif kind == "point" and 1 <= len(fields) <= 3:
        light = {"type": "point", "position": _floats(fields[0], 3, "--light position")}
        if len(fields) == 3:
            light["attenuation"] = _floats(fields[2], 3, "--light attenuation")
    else:
        raise CliError(f"--light: expected dir:x,y,z[:r,g,b] or point:x,y,z[:r,g,b[:c1,c2,c3]], got {text!r}")
    if len(fields) >= 2:
        light["color"] = _floats(fields[1], 3, "--light color")
    return light


def _parse_size(text: str) -> tuple[int, int]:
    try:
        if "x" in text:
            w, h = text.lower().split("x")
            return int(w), int(h)
        return int(text), int(text)
    except ValueError as exc:
        raise CliError(f"--size: expected N or WxH, got {text!r}") from exc


def build_scene(args: argparse.Namespace) -> Scene:
    """The scene file (if any) with the command-line flags applied on top, validated."""
    data: dict[str, Any] = {}
    if args.scene:
        try:
            data = json.loads(Path(args.scene).read_text())
        except (OSError, ValueError) as exc:
            raise CliError(f"--scene {args.scene}: {exc}") from exc
        if not isinstance(data, dict):
            raise CliError(f"--scene {args.scene}: expected a JSON object")
    material = data.setdefault("material", {})
    for name in ("ka", "kd", "ks", "m"):
        if getattr(args, name) is not None:
            material[name] = getattr(args, name)
    output = data.setdefault("output", {})
    if args.size:
        output["width"], output["height"] = _parse_size(args.size)
    for name in ("samples", "tone", "bits"):
        if getattr(args, name) is not None:
            output[name] = getattr(args, name)
    if args.transparent:
        output["transparent"] = True
    camera = data.setdefault("camera", {})
    for name in ("azimuth", "elevation"):
        if getattr(args, name) is not None:
            camera[name] = getattr(args, name)
    if args.shading:
        data["shading"] = args.shading
    if args.specular_model:
        data["specular_model"] = args.specular_model
    if args.light:
        data["lights"] = [parse_light(text) for text in args.light]
    try:
        return Scene.model_validate(data)
    except ValidationError as exc:
        raise CliError(_validation_message(exc)) from exc


def _load_mesh(name: str, max_triangles: int | None = None):
    from app.mesh.load import MeshError, builtin_names, load_builtin, load_mesh

    try:
        if name in builtin_names():
            return load_builtin(name)
        if not Path(name).exists():
            raise CliError(f"{name}: no such file and not a built-in mesh ({', '.join(builtin_names())})")
        return load_mesh(name) if max_triangles is None else load_mesh(name, max_triangles=max_triangles)
    except MeshError as exc:
        raise CliError(f"{name}: {exc}") from exc


def cmd_render(args: argparse.Namespace) -> int:
    from app.common.files import write_atomic
    from app.gpu.renderer import Renderer
    from app.pipeline import render_png

    scene = build_scene(args)
    mesh = _load_mesh(args.mesh)
    renderer = Renderer(backend=args.backend)
    result = render_png(renderer, scene, mesh)
    write_atomic(args.output, result.png)
    if args.verbose:
        times = ", ".join(f"{k} {v * 1000:.1f} ms" for k, v in result.timings.items())
        size = f"{result.width}x{result.height}"
        print(f"{args.output}: {size} {result.variant} samples={result.samples}; {times}")
        print(f"shading: {result.shading} ({result.reason})")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from app.gpu.renderer import Renderer

    info = Renderer(backend=args.backend).info()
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
    from app.mesh.load import builtin_info

    for item in builtin_info():
        print(f"{item['name']:12s} {item['triangles']:>8d} triangles  {item['description']}")
    return 0


def _add_render_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scene", help="scene JSON file (flags override its fields)")
    p.add_argument("--shading", choices=["flat", "gouraud", "phong", "auto"])
    p.add_argument("--specular-model", choices=["phong", "blinn"])
    p.add_argument("--size", help="N or WxH pixels")
    for name in ("ka", "kd", "ks", "m"):
        p.add_argument(f"--{name}", type=float)
    p.add_argument(
        "--light", action="append", help="dir:x,y,z[:r,g,b] or point:x,y,z[:r,g,b[:c1,c2,c3]]; repeatable"
    )
    p.add_argument("--samples", type=int)
    p.add_argument("--tone", choices=["clamp", "normalize", "log"])
    p.add_argument("--bits", type=int, choices=[8, 16])
    p.add_argument("--transparent", action="store_true")
    p.add_argument("--azimuth", type=float)
    p.add_argument("--elevation", type=float)
    p.add_argument(
        "--backend", choices=["egl", "osmesa"], help="default: $FACET_GL_BACKEND, else EGL then OSMesa"
    )


CORE_COMMANDS = ("render", "info", "schema", "meshes")


def make_parser(extensions: bool = True) -> argparse.ArgumentParser:
    """All sub-commands; ``extensions=False`` leaves out serve/thumbs/bench, whose modules import
    much more (every benchmark, asyncio) than a single ``facet render`` needs."""
    parser = argparse.ArgumentParser(prog="facet", description="Headless Phong-model mesh renderer")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("render", help="render a mesh file or built-in to a PNG")
    p.add_argument("mesh", help="mesh file (STL/OBJ/PLY/OFF/GLB/glTF) or built-in name")
    p.add_argument("-o", "--output", required=True, help="output PNG path (written atomically)")
    p.add_argument("-v", "--verbose", action="store_true")
    _add_render_flags(p)
    p.set_defaults(func=cmd_render)
    p = sub.add_parser("info", help="GL backend, renderer, version and limits")
    p.add_argument("--backend", choices=["egl", "osmesa"])
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_info)
    p = sub.add_parser("schema", help="print the scene JSON schema")
    p.set_defaults(func=cmd_schema)
    p = sub.add_parser("meshes", help="list the built-in meshes")
    p.set_defaults(func=cmd_meshes)
    for register in _extensions() if extensions else []:
        register(sub)
    return parser


def _extensions() -> list:
    """Sub-commands that live in their own modules (serve, thumbs, bench)."""
    found = []
    for module_name in ("app.cli.serve", "app.cli.thumbs", "app.cli.bench"):
        try:
            module = __import__(module_name, fromlist=["register"])
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue
        found.append(module.register)
    return found


def main(argv: list[str] | None = None) -> int:
    from app.gpu.context import GLUnavailable

    words = sys.argv[1:] if argv is None else argv
    args = make_parser(extensions=not (words and words[0] in CORE_COMMANDS)).parse_args(words)
    try:
        return int(args.func(args))
    except CliError as exc:
        return _fail(str(exc))
    except GLUnavailable as exc:
        print(f"facet: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        return _fail(f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
