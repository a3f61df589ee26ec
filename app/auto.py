"""``shading: "auto"``: the cheapest mode expected to stay within the scene's error budget."""

from __future__ import annotations

from .meshes import Mesh
from .scene import Scene
from .shaders import Shading


def choose_shading(scene: Scene, mesh: Mesh) -> tuple[Shading, str]:
    """(mode, reason). An explicit mode is returned as asked."""
    if scene.shading != "auto":
        return scene.shading, "requested"
    return "phong", "auto: no error model available, using the accurate mode"
