"""Overrides of a scene's fields by short names, shared by every front door: the CLI flags
(``--ks 0.5 --size 512x256 --light dir:0,0,1``), the HTTP GET query (``?ks=0.5&light=...``), the
contact sheet's varied fields and the Python API's keyword arguments (``render(mesh, ks=0.5)``).

A short name (``ALIASES``) stands for a dotted scene path (``ks`` -> ``material.ks``); ``size``
sets width and height; ``light`` (repeatable) replaces the lights, each written
``dir:x,y,z[:r,g,b]`` or ``point:x,y,z[:r,g,b[:c1,c2,c3]]``. Every error is a ``UsageError`` with
one line naming the field at fault.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from pydantic import ValidationError

from app.common.errors import UsageError
from app.scene.contract import Scene

DOTTED_PATH = r"[a-z_]+(\.[a-z_0-9]+)*"

ALIASES = {
    **{k: f"material.{k}" for k in ("ka", "kd", "ks", "m", "diffuse_color", "specular_color")},
    "od": "material.diffuse_color",
    "os": "material.specular_color",
    "color": "material.diffuse_color",
    **{
        k: f"camera.{k}" for k in ("azimuth", "elevation", "fov", "projection", "zoom", "eye", "target", "up")
    },
    **{
        k: f"output.{k}"
        for k in ("width", "height", "samples", "tone", "log_k", "bits", "transparent", "srgb", "precision",
                  "format", "quality", "lossless")
    },
    "background": "output.background",
    **{
        k: k
        for k in ("ambient", "shading", "specular_model", "viewer", "error_budget", "coordinates", "preset")
    },
    "material_source": "material.source",
    "crease_angle": "normals.crease_angle",
}


def deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``extra`` merged in, nested dicts merged key by key (``extra`` wins)."""
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def nested(path: str, value: Any) -> dict[str, Any]:
    """``"a.b.c", v`` -> ``{"a": {"b": {"c": v}}}``."""
    out: dict[str, Any] = {}
    node = out
    parts = path.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def _floats(text: str, count: int, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError as exc:
        raise UsageError(
            f"{what}: expected {count} comma-separated numbers, got {text!r}", field="light"
        ) from exc
    if len(values) != count:
        raise UsageError(f"{what}: expected {count} comma-separated numbers, got {text!r}", field="light")
    return values


def parse_light(text: str) -> dict[str, Any]:
    """``dir:x,y,z[:r,g,b]`` or ``point:x,y,z[:r,g,b[:c1,c2,c3]]`` -> a light's fields."""
    kind, _, rest = text.partition(":")
    fields = rest.split(":") if rest else []
    if kind in ("dir", "directional") and 1 <= len(fields) <= 2:
        light: dict[str, Any] = {"type": "directional", "direction": _floats(fields[0], 3, "light direction")}
    elif kind == "point" and 1 <= len(fields) <= 3:
        light = {"type": "point", "position": _floats(fields[0], 3, "light position")}
        if len(fields) == 3:
            light["attenuation"] = _floats(fields[2], 3, "light attenuation")
    else:
        expected = "dir:x,y,z[:r,g,b] or point:x,y,z[:r,g,b[:c1,c2,c3]]"
        raise UsageError(f"light: expected {expected}, got {text!r}", field="light")
    if len(fields) >= 2:
        light["color"] = _floats(fields[1], 3, "light color")
    return light


def parse_size(value: Any) -> tuple[int, int]:
    """``512``, ``"512"``, ``"640x480"`` or ``(640, 480)`` -> (width, height)."""
    try:
        if isinstance(value, (tuple, list)) and len(value) == 2:
            return int(value[0]), int(value[1])
        if isinstance(value, int):
            return value, value
        text = str(value).lower()
        if "x" in text:
            width, height = text.split("x")
            return int(width), int(height)
        return int(text), int(text)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"size: expected N or WxH, got {value!r}", field="size") from exc


def validation_message(exc: ValidationError, prefix: str = "") -> str:
    """One line naming every field at fault: ``material.ks: Input should be ...; ...``."""
    parts = []
    for error in exc.errors():
        where = ".".join(str(p) for p in error["loc"]) or "scene"
        parts.append(f"{prefix}{where}: {error['msg']}")
    return "; ".join(parts)


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Scene data with the short-name ``overrides`` applied. A None value is set as None (e.g.
    ``crease_angle=None``: the lecture's plain average); callers leave out what was not given."""
    out = dict(data)
    for key, value in overrides.items():
        if key == "size":
            width, height = parse_size(value)
            out = deep_merge(out, {"output": {"width": width, "height": height}})
        elif key in ("light", "lights"):
            if not isinstance(value, (str, Mapping, list, tuple)):
                shown = repr(value)[:80]
                raise UsageError(f"{key}: expected a light or a list of lights, got {shown}", field=key)
            items = [value] if isinstance(value, (str, Mapping)) else list(value)
            out["lights"] = [parse_light(v) if isinstance(v, str) else dict(v) for v in items]
        elif key in ALIASES:
            out = deep_merge(out, nested(ALIASES[key], value))
        else:
            known = ", ".join(sorted([*ALIASES, "size", "light"]))
            raise UsageError(f"unknown scene override {key!r}; known: {known}", field=key)
    return out


def build_scene(base: Scene | Mapping[str, Any] | None = None, **overrides: Any) -> Scene:
    """``base`` (a Scene, scene data or None for the defaults) with ``overrides``, validated."""
    data = base.model_dump(mode="json") if isinstance(base, Scene) else dict(base or {})
    try:
        return Scene.model_validate(apply_overrides(data, overrides))
    except ValidationError as exc:
        first = exc.errors()[0]["loc"] if exc.errors() else ()
        raise UsageError(validation_message(exc), field=".".join(map(str, first)) or None) from None
