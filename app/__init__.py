"""Facet: headless Phong-model mesh renderer.

The Python API (docs/python.md)::

    from app import render, Renderer, Scene
    render("teapot", shading="gouraud", ks=0.5, size=512).save("teapot.png")

The names below are imported on first use, so ``import app.scene`` (or any other part) does not
pull in the GL stack.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from app.settings import RENDERER_VERSION, VERSION

__version__ = VERSION

_EXPORTS = {
    "render": "app.library",
    "Renderer": "app.library",
    "RenderResult": "app.pipeline",
    "Scene": "app.scene",
    "Material": "app.scene",
    "Camera": "app.scene",
    "Output": "app.scene",
    "DirectionalLight": "app.scene",
    "PointLight": "app.scene",
    "DepthCue": "app.scene",
    "Normals": "app.scene",
    "Mesh": "app.mesh",
    "load_mesh": "app.mesh",
    "mesh_from_arrays": "app.mesh",
    "FacetError": "app.common.errors",
    "MeshError": "app.common.errors",
    "UsageError": "app.common.errors",
}
__all__ = [
    "RENDERER_VERSION", "Camera", "DepthCue", "DirectionalLight", "FacetError", "Material", "Mesh",
    "MeshError", "Normals", "Output", "PointLight", "RenderResult", "Renderer", "Scene", "UsageError",
    "__version__", "load_mesh", "mesh_from_arrays", "render",
]

if TYPE_CHECKING:  # pragma: no cover - what the lazy names are, for type checkers
    from app.common.errors import FacetError, MeshError, UsageError
    from app.library import Renderer, render
    from app.mesh import Mesh, load_mesh, mesh_from_arrays
    from app.pipeline import RenderResult
    from app.scene import Camera, DepthCue, DirectionalLight, Material, Normals, Output, PointLight, Scene


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'app' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
