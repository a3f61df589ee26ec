"""The data folders shipped beside the code: ``shaders/`` (GLSL) and ``meshes/`` (built-in PLYs).

In a source checkout (a clone, a worktree, an editable install) they are read from the checkout
that holds the imported ``app`` package, so a worktree never runs another checkout's shaders
(an editable install maps ``app.glsl`` to the folder of the checkout it was installed from). In an
installed wheel they are the package data ``app.glsl`` and ``app.mesh_data`` (pyproject.toml).
"""

from __future__ import annotations

import functools
import importlib.util
from importlib import resources
from pathlib import Path
from types import ModuleType
from typing import Any

_CHECKOUT = Path(__file__).resolve().parents[2]  # the folder above app/
_PACKAGES = {"shaders": "app.glsl", "meshes": "app.mesh_data"}


@functools.cache
def data_folder(name: str) -> Any:
    """``shaders`` or ``meshes``: a Path in a checkout, else an importlib.resources Traversable."""
    local = _CHECKOUT / name
    if (_CHECKOUT / "pyproject.toml").is_file() and local.is_dir():
        return local
    return resources.files(_PACKAGES[name])


def read_text(folder: str, name: str) -> str:
    return str(data_folder(folder).joinpath(name).read_text(encoding="utf-8"))


def read_bytes(folder: str, name: str) -> bytes:
    return bytes(data_folder(folder).joinpath(name).read_bytes())


def load_script(folder: str, name: str) -> ModuleType:
    """A Python file of a data folder as a module (e.g. meshes/make_builtins.py for the benchmarks);
    ImportError if it is not there (an installed wheel ships no scripts)."""
    path = data_folder(folder).joinpath(name)
    spec = importlib.util.spec_from_file_location(f"facet_{folder}_{name.removesuffix('.py')}", str(path))
    if spec is None or spec.loader is None or not path.is_file():
        raise ImportError(f"{folder}/{name} is not installed")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
