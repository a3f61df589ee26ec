"""The Python API (docs/python.md):

    from app import render, Renderer, Scene
    render("part.stl", ks=0.5, size=512).save("part.png")

``render(mesh, scene=None, **overrides)`` takes a mesh as a file path, file bytes, a built-in
name, a ``trimesh.Trimesh`` (or ``trimesh.Scene``), a ``Mesh``, or ``(vertices, faces[, normals])``
arrays; a ``Scene`` (or its JSON-like dict) and the same short overrides as the CLI flags
(``shading="gouraud"``, ``ks=0.5``, ``size=512`` or ``size=(640, 480)``, ``light=["dir:0,1,1"]``,
``azimuth=30``, ``format="webp"``...). It returns a ``RenderResult`` (``.data`` in its
``.format``, PNG unless the scene names another; ``.png``, ``.to_numpy()``, ``.to_pil()``,
``.save(path)``, the chosen shading, variant and precision, and timings; notebooks show it).

A GL context belongs to one thread. ``render`` keeps one warm renderer per thread; a ``Renderer``
(a context manager) is one you hold yourself, usable only from the thread that created it.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from app.common.errors import UsageError
from app.gpu import GLRenderer, WrongThread
from app.mesh import Mesh, builtin_names, load_builtin, load_mesh, mesh_from_arrays
from app.mesh.load import scene_arrays
from app.pipeline import RenderResult, render_png
from app.scene import Scene, build_scene
from app.settings import DEFAULT_COMPRESS_LEVEL

__all__ = ["RenderResult", "Renderer", "as_mesh", "render"]


def as_mesh(mesh: Any, file_type: str | None = None, entry: str | None = None) -> Mesh:
    """Any accepted mesh input as a validated ``Mesh`` (raises MeshError or UsageError);
    ``entry``: which mesh of a ``.zip`` (path or bytes; default its only one)."""
    if isinstance(mesh, Mesh):
        return mesh
    if isinstance(mesh, (bytes, bytearray, memoryview)):
        return load_mesh(bytes(mesh), file_type, entry=entry)
    if isinstance(mesh, str) and mesh in builtin_names() and not Path(mesh).exists():
        return load_builtin(mesh)
    if isinstance(mesh, (str, os.PathLike)):
        return load_mesh(mesh, file_type, entry=entry)
    if hasattr(mesh, "graph") and hasattr(mesh, "geometry"):  # a trimesh.Scene: transforms applied
        vertices, faces, normals = scene_arrays(mesh)
        return mesh_from_arrays(vertices, faces, name="scene", normals=normals)
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):  # a trimesh.Trimesh or alike
        name = str(getattr(mesh, "metadata", {}).get("name") or "trimesh")
        return mesh_from_arrays(np.asarray(mesh.vertices), np.asarray(mesh.faces), name=name)
    if isinstance(mesh, (tuple, list)) and len(mesh) in (2, 3):
        return mesh_from_arrays(mesh[0], mesh[1], normals=mesh[2] if len(mesh) == 3 else None)
    raise UsageError(
        f"cannot render a {type(mesh).__name__}: give a file path, file bytes, a built-in name "
        f"({', '.join(builtin_names())}), a trimesh.Trimesh or (vertices, faces[, normals])",
        field="mesh",
    )


def as_scene(scene: Scene | Mapping[str, Any] | None, overrides: Mapping[str, Any]) -> Scene:
    if scene is not None and not isinstance(scene, (Scene, Mapping)):
        raise UsageError(f"scene must be a Scene or a dict, not {type(scene).__name__}", field="scene")
    if isinstance(scene, Scene) and not overrides:
        return scene
    return build_scene(scene, **overrides)


class Renderer:
    """A warm GL context (compiled programs, uploaded meshes, render targets) for many renders.

        with Renderer() as r:
            for path in paths:
                r.render(path, size=256).save(path + ".png")

    It must be used from the thread that created it (a GL context is current on one thread);
    another thread gets a ``WrongThread`` error. ``backend``: "egl" or "osmesa" (default:
    FACET_GL_BACKEND, else EGL then OSMesa).
    """

    def __init__(self, backend: str | None = None, compress_level: int = DEFAULT_COMPRESS_LEVEL):
        self.compress_level = compress_level
        self._gl: GLRenderer | None = GLRenderer(backend)
        self.backend = self._gl.gl.backend

    def _renderer(self) -> GLRenderer:
        if self._gl is None:
            raise UsageError("this Renderer is closed")
        if threading.get_ident() != self._gl.thread:
            raise WrongThread(
                "this Renderer was created on another thread; a GL context is current on one thread "
                "only: create one Renderer per thread (or call app.render, which keeps one per thread)"
            )
        return self._gl

    def render(
        self,
        mesh: Any,
        scene: Scene | Mapping[str, Any] | None = None,
        *,
        entry: str | None = None,
        **overrides: Any,
    ) -> RenderResult:
        """One image of ``mesh`` (see ``as_mesh``; ``entry``: which mesh of a .zip) under ``scene``
        with ``overrides`` applied."""
        renderer, loaded = self._renderer(), as_mesh(mesh, entry=entry)
        return render_png(renderer, as_scene(scene, overrides), loaded, self.compress_level)

    def info(self) -> dict[str, Any]:
        """GL backend, renderer string, version, limits and cache statistics."""
        return self._renderer().info()

    def close(self) -> None:
        """Release the GL context (from the thread that created it)."""
        if self._gl is not None:
            self._renderer().release()
            self._gl = None

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_per_thread = threading.local()


def render(mesh: Any, scene: Scene | Mapping[str, Any] | None = None, *, entry: str | None = None,
           **overrides: Any) -> RenderResult:
    """Render ``mesh`` (a path, bytes, a .zip, a built-in name, a trimesh.Trimesh, or arrays) under
    ``scene`` with ``overrides`` (the CLI's short names); ``entry``: which mesh of a .zip (default
    its only one). Keeps a warm Renderer per thread."""
    renderer: Renderer | None = getattr(_per_thread, "renderer", None)
    if renderer is None:
        renderer = _per_thread.renderer = Renderer()
    return renderer.render(mesh, scene, entry=entry, **overrides)
