"""What the render-like sub-commands share: the scene flags (``--ks``, ``--size``, ``--light``...)
and how they and a ``--scene`` file become a validated Scene; a mesh argument (a file or a
built-in name)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from app.common.errors import UsageError
from app.mesh import Mesh, builtin_names, load_builtin, load_mesh
from app.scene import Scene, build_scene
from app.scene.presets import PRESETS
from app.settings import GL_BACKENDS

SCENE_FLAGS = ("ka", "kd", "ks", "m", "size", "samples", "tone", "bits", "azimuth", "elevation", "shading",
               "specular_model", "light", "quality")


def add_render_flags(p: argparse.ArgumentParser) -> None:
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
    p.add_argument("--quality", type=int,
                   help="webp/avif/jpeg quality, 1-100 (default: webp 90, avif 80, jpeg 90)")
    p.add_argument("--lossless", action="store_true", help="webp: lossless (the same pixels as the PNG)")
    p.add_argument("--azimuth", type=float)
    p.add_argument("--elevation", type=float)
    p.add_argument("--preset", choices=[*PRESETS, "none"],
                   help="studio: key/fill/rim lights from the iso view (flags and --scene fields win)")
    p.add_argument("--material-source", choices=["file", "scene"],
                   help="file (default): the mesh file's own materials where it has them; scene: ignore them")
    p.add_argument("--crease", metavar="DEGREES|none",
                   help="crease angle of vertex normals (none: the lecture's plain average everywhere)")
    p.add_argument(
        "--backend", choices=list(GL_BACKENDS), help="default: $FACET_GL_BACKEND, else EGL then OSMesa"
    )


def scene_from_args(args: argparse.Namespace, default_preset: str | None = None) -> Scene:
    """The scene file (if any) with the command-line flags applied on top, validated.
    ``default_preset``: the preset when neither ``--preset`` nor the scene file names one."""
    data: Any = {}
    if args.scene:
        try:
            data = json.loads(Path(args.scene).read_text())
        except (OSError, ValueError) as exc:
            raise UsageError(f"--scene {args.scene}: {exc}") from exc
        if not isinstance(data, dict):
            raise UsageError(f"--scene {args.scene}: expected a JSON object")
    overrides = {name: getattr(args, name) for name in SCENE_FLAGS if getattr(args, name) is not None}
    for flag in ("transparent", "lossless"):
        if getattr(args, flag):
            overrides[flag] = True
    if args.preset is not None or "preset" not in data:
        preset = args.preset or default_preset
        data["preset"] = None if preset == "none" else preset
    if args.material_source is not None:
        data.setdefault("material", {})["source"] = args.material_source
    if args.crease is not None:
        data.setdefault("normals", {})["crease_angle"] = _crease(args.crease)
    return build_scene(data, **overrides)


def _crease(text: str) -> float | None:
    if text == "none":
        return None
    try:
        return float(text)
    except ValueError:
        raise UsageError(f"--crease: expected an angle in degrees or none, got {text!r}") from None


def mesh_from_arg(name: str, entry: str | None = None) -> Mesh:
    """A built-in by name, else a mesh file (``entry``: which mesh of a .zip)."""
    if name in builtin_names() and entry is None:
        return load_builtin(name)
    if not Path(name).exists():
        raise UsageError(f"{name}: no such file and not a built-in mesh ({', '.join(builtin_names())})")
    return load_mesh(name, entry=entry)
