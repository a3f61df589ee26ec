"""Scenes from GET query parameters (``GET /v1/render/{mesh}?ks=0.5&m=20&light=dir:0,0,1``):
the short names of app/scene/overrides.py for the common fields, any other field by its dotted
path, repeatable ``light``, a whole ``scene`` JSON that the other parameters override. Values are
JSON where they parse as JSON (NaN/Infinity refused), else strings.

Bounds before work: a parameter's JSON is at most ``MAX_QUERY_JSON_BYTES`` and nests arrays and
objects at most ``MAX_JSON_DEPTH`` deep (counted in one pass over the text before it is parsed,
so ``?scene=[[[[...`` never reaches the parser's recursion); every parse error is a 422 naming the
parameter, never a 500."""

from __future__ import annotations

import json
import re
from typing import Any

from starlette.requests import Request

from app.common.errors import FacetError
from app.scene import ALIASES, DOTTED_PATH, deep_merge, nested, parse_light
from app.settings import MAX_JSON_DEPTH, MAX_QUERY_JSON_BYTES

_STRUCTURE = re.compile(r'"(?:[^"\\]|\\.)*"?|[\[\]{}]')  # a string (skipped whole) or a bracket


def _param(name: str, description: str, schema: dict[str, Any] | None = None) -> dict[str, Any]:
    return {
        "name": name,
        "in": "query",
        "required": False,
        "schema": schema or {"type": "string"},
        "description": description,
    }


QUERY_DOC = [_param(k, f"scene.{v}") for k, v in ALIASES.items()] + [
    _param(
        "light",
        "repeatable: dir:x,y,z[:r,g,b] or point:x,y,z[:r,g,b[:c1,c2,c3]]; replaces the lights",
        {"type": "array", "items": {"type": "string"}},
    ),
    _param("scene", "a whole scene as JSON; the other parameters override its fields (and any other "
           "scene field may be given by its dotted path, e.g. depth_cue.s_back=0.3)"),
]


def _reject_constant(text: str) -> Any:
    raise ValueError(f"{text} is not allowed")


def json_depth(text: str) -> int:
    """The deepest nesting of arrays and objects in JSON ``text`` (brackets inside strings not
    counted); linear in the text, no recursion."""
    depth = deepest = 0
    for match in _STRUCTURE.finditer(text):
        token = match.group()
        if token in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif token in "]}":
            depth -= 1
    return deepest


def bounded_json(text: str, key: str) -> Any:
    """``text`` parsed as JSON within the size and depth bounds: ValueError if it is not JSON (or
    uses NaN/Infinity), a 422 naming ``key`` if it is over a bound."""
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_QUERY_JSON_BYTES:
        raise FacetError(f"{key[:40]}: {size} bytes, over the limit of {MAX_QUERY_JSON_BYTES}", 422, key[:40])
    if json_depth(text) > MAX_JSON_DEPTH:
        raise FacetError(
            f"{key[:40]}: JSON nested more than {MAX_JSON_DEPTH} levels deep", 422, key[:40]
        )
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except RecursionError:  # not reached within the depth bound; a 422 all the same
        raise ValueError("nested too deeply") from None


def _query_value(text: str, key: str) -> Any:
    try:
        return bounded_json(text, key)
    except ValueError:
        if "," in text:
            return [_query_value(p, key) for p in text.split(",")]
        return text


def scene_from_query(request: Request) -> tuple[dict[str, Any], dict[str, str]]:
    """Flattened query parameters -> scene dict, and the map scene path -> parameter name."""
    data: dict[str, Any] = {}
    used: dict[str, str] = {}
    seen: set[str] = set()
    lights = []
    for key, value in request.query_params.multi_items():
        if key == "light":
            lights.append(parse_light(value))  # a UsageError (422) naming the light
            continue
        if key in seen:
            raise FacetError(f"{key}: given more than once", 422, key)
        seen.add(key)
        if key == "scene":
            try:
                base = bounded_json(value, key)
            except ValueError as exc:
                raise FacetError(f"scene: invalid JSON ({exc})", 422, "scene") from None
            if not isinstance(base, dict):
                raise FacetError("scene: expected a JSON object", 422, "scene")
            data = deep_merge(base, data)
            continue
        path = ALIASES.get(key, key)
        if not re.fullmatch(DOTTED_PATH, path):
            raise FacetError(f"{key[:40]}: unknown scene parameter", 422, key[:40])
        used[path] = key
        data = deep_merge(data, nested(path, _query_value(value, key)))
    if lights:
        data["lights"] = lights
        used["lights"] = "light"
    return data, used


def query_field(field_name: str | None, used: dict[str, str]) -> str | None:
    if not field_name:
        return field_name
    path = field_name.removeprefix("scene.")
    for candidate, key in sorted(used.items(), key=lambda kv: -len(kv[0])):
        if path == candidate or path.startswith(candidate + ".") or path.startswith(candidate + "["):
            return key
    return path
