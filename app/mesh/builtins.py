"""The built-in meshes (``meshes/``, made by ``meshes/make_builtins.py``): an allow-list of names,
never a path; each parsed once per process."""

from __future__ import annotations

import functools
import json
from typing import Any

from app.common import resources
from app.common.errors import MeshError
from app.mesh.load import load_bytes
from app.mesh.model import Mesh


@functools.lru_cache(maxsize=1)
def _index() -> dict[str, dict[str, Any]]:
    try:
        meta = json.loads(resources.read_text("meshes", "builtins.json"))
    except (OSError, ModuleNotFoundError) as exc:
        raise MeshError("the built-in meshes are not installed", 500) from exc
    return {m["name"]: m for m in meta["meshes"]}


def builtin_names() -> list[str]:
    return list(_index())


def builtin_info() -> list[dict[str, Any]]:
    """name, description, triangles, vertices of every built-in mesh."""
    keys = ("name", "description", "triangles", "vertices")
    return [{k: m[k] for k in keys} for m in _index().values()]


def load_builtin(name: str) -> Mesh:
    """A built-in mesh by name (an allow-list, never a path); cached."""
    if not isinstance(name, str) or name not in _index():
        shown = repr(name)[:60]
        raise MeshError(f"unknown built-in mesh {shown}; valid names: {', '.join(builtin_names())}", 404)
    return _load_builtin(name)


@functools.cache
def _load_builtin(name: str) -> Mesh:
    data = resources.read_bytes("meshes", _index()[name]["file"])
    return load_bytes(data, "ply", name, max_triangles=1 << 62)
