"""The scene contract: what validation accepts and rejects, with the field named."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError

from app.scene import DirectionalLight, Scene, parse_scene
from app.settings import MAX_LIGHTS


def _error_fields(text: str) -> set[str]:
    with pytest.raises(ValidationError) as info:
        parse_scene(text)
    return {".".join(str(p) for p in e["loc"]) for e in info.value.errors()}


def test_defaults_are_valid_and_canonical() -> None:
    a, b = Scene(), parse_scene("{}")
    assert a == b
    assert a.canonical_json() == b.canonical_json() and a.digest() == b.digest()
    assert json.loads(a.canonical_json())["material"]["m"] == 11.0


def test_canonical_json_ignores_key_order() -> None:
    one = parse_scene('{"material": {"ka": 0.1, "kd": 0.2}, "shading": "flat"}')
    two = parse_scene('{"shading": "flat", "material": {"kd": 0.2, "ka": 0.1}}')
    assert one.digest() == two.digest()
    assert one.digest() != Scene().digest()


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('{"material": {"m": -1}}', "material.m"),
        ('{"material": {"m": 2e9}}', "material.m"),
        ('{"material": {"ka": -0.1}}', "material.ka"),
        ('{"material": {"kd": 1.5}}', "material.kd"),
        ('{"material": {"ks": NaN}}', "material.ks"),
        ('{"ambient": [1, Infinity, 0]}', "ambient.1"),
        ('{"output": {"width": 0}}', "output.width"),
        ('{"output": {"samples": 9}}', "output.samples"),
        ('{"output": {"bits": 12}}', "output.bits"),
        ('{"lights": [{"type": "point", "attenuation": [0, 0, 0]}]}', "lights.0.point"),
        ('{"lights": [{"type": "directional", "direction": [0, 0, 0]}]}', "lights.0.directional"),
        ('{"lights": [{"type": "spot"}]}', "lights.0"),
        ('{"camera": {"fov": 0}}', "camera.fov"),
        ('{"shading": "wireframe"}', "shading"),
        ('{"unknown": 1}', "unknown"),
        ('{"material": {"shininess": 3}}', "material.shininess"),
    ],
)
def test_rejects_meaningless_values_naming_the_field(text: str, field: str) -> None:
    assert field in _error_fields(text)


def test_light_count_limit() -> None:
    assert len(Scene(lights=[DirectionalLight()] * MAX_LIGHTS).lights) == MAX_LIGHTS
    assert "lights" in _error_fields(json.dumps({"lights": [{"type": "directional"}] * (MAX_LIGHTS + 1)}))


def test_pixel_limit() -> None:
    assert "output" in _error_fields('{"output": {"width": 8192, "height": 8192}}')


def test_camera_up_parallel_to_view_is_rejected() -> None:
    assert "camera" in _error_fields('{"camera": {"eye": [0, 5, 0], "up": [0, 1, 0]}}')


def test_json_schema_is_exported() -> None:
    schema = Scene.model_json_schema()
    assert schema["additionalProperties"] is False
    assert {"material", "lights", "camera", "output", "shading"} <= set(schema["properties"])


def test_an_override_of_none_sets_none_and_the_cli_leaves_out_what_is_not_given() -> None:
    """``crease_angle=None`` is the lecture's plain average (it used to be dropped, silently keeping
    the 43° default); a None for a field that takes no None is an error naming it, not ignored."""
    from app.common.errors import UsageError
    from app.scene import build_scene

    assert build_scene(None).normals.crease_angle == 43.0
    assert build_scene(None, crease_angle=None).normals.crease_angle is None
    for key in ("ks", "size", "light"):
        with pytest.raises(UsageError) as info:
            build_scene(None, **{key: None})
        assert key in str(info.value) or key in (info.value.field or "")


def _unbounded(schema: object, where: str = "") -> list[str]:
    """The arrays without maxItems and the maps without maxProperties anywhere in a JSON schema."""
    found: list[str] = []
    if isinstance(schema, dict):
        if schema.get("type") == "array" and "maxItems" not in schema:
            found.append(where or "(root)")
        if schema.get("type") == "object" and schema.get("additionalProperties") not in (None, False) \
                and "maxProperties" not in schema:
            found.append(where or "(root)")
        for key, value in schema.items():
            found += _unbounded(value, f"{where}.{key}" if where else key)
    elif isinstance(schema, list):
        for i, value in enumerate(schema):
            found += _unbounded(value, f"{where}[{i}]")
    return found


def test_every_list_and_map_of_the_contract_is_bounded() -> None:
    # bound before work (issue 19): nothing in a scene grows with the request but up to a stated limit
    from app.service.sheet import SheetRequest

    assert _unbounded(Scene.model_json_schema()) == []
    assert _unbounded(SheetRequest.model_json_schema()) == []
    assert _unbounded({"type": "array"}) == ["(root)"]  # the walker finds what it looks for
