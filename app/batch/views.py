"""The views of a batch thumbnail (iso, front, side, top, scene, turntable:N) and the batch's user
error."""

from __future__ import annotations

from collections.abc import Sequence

from app.common.errors import UsageError
from app.scene import Scene
from app.scene.presets import ISO_AZIMUTH, ISO_ELEVATION

VIEW_ANGLES: dict[str, tuple[float, float]] = {  # (azimuth, elevation) in degrees
    "iso": (ISO_AZIMUTH, ISO_ELEVATION),
    "front": (0.0, 0.0),
    "side": (90.0, 0.0),
    "top": (0.0, 90.0),
}
MAX_TURNTABLE = 360



class BatchError(UsageError):
    """A user error in a batch request (bad view, missing source, colliding outputs)."""


def parse_views(spec: str | Sequence[str]) -> list[str]:
    """``"iso,front"``, ``["top", "turntable:8"]`` -> view ids in order, without duplicates
    (turntable views are ``turn000:8`` ... ``turn007:8``; ``view_label`` drops the ``:8``)."""
    items = [spec] if isinstance(spec, str) else list(spec)
    labels: list[str] = []
    for item in items:
        for word in (w.strip().lower() for w in item.split(",")):
            if not word:
                continue
            if word in VIEW_ANGLES or word == "scene":
                new = [word]
            elif word.startswith("turntable:"):
                count = word.partition(":")[2]
                if not count.isdigit() or not 1 <= int(count) <= MAX_TURNTABLE:
                    raise BatchError(f"view {word!r}: turntable:N needs 1 <= N <= {MAX_TURNTABLE}")
                if any(label.startswith("turn") for label in labels):
                    raise BatchError("give at most one turntable:N view")
                new = [f"turn{i:03d}:{count}" for i in range(int(count))]
            else:
                raise BatchError(f"unknown view {word!r}: use iso, front, top, side, scene or turntable:N")
            labels.extend(label for label in new if label not in labels)
    if not labels:
        raise BatchError("no views given")
    return labels


def view_label(view: str) -> str:
    """The name used in file names and the manifest: turntable views drop their ``:N``."""
    return view.partition(":")[0]


def view_scene(scene: Scene, view: str) -> Scene:
    """The scene seen from ``view``: the camera orbits to the view's angles (eye cleared); the
    rest of the camera (fov, zoom, projection, target) is the scene's. ``scene`` keeps it all."""
    if view == "scene":
        return scene
    if view.startswith("turn"):
        index, _, count = view[4:].partition(":")
        azimuth, elevation = 360.0 * int(index) / int(count), scene.camera.elevation
    else:
        azimuth, elevation = VIEW_ANGLES[view]
    camera = scene.camera.model_copy(update={"azimuth": azimuth, "elevation": elevation, "eye": None})
    return scene.model_copy(update={"camera": type(scene.camera).model_validate(camera.model_dump())})
