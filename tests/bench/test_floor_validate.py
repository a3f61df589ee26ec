"""``bench/floor.py --validate``: the validating floor's model is the size of Facet's scene,
validates the scene ``facet render`` builds, and refuses a bad one naming the field."""

from __future__ import annotations

import inspect
import json
import subprocess
import sys
import typing
from pathlib import Path

import pydantic
import pytest
from pydantic import BaseModel

from app.scene import Scene

BENCH = Path(__file__).resolve().parents[2] / "bench"
sys.path.insert(0, str(BENCH))
import floor_scene  # noqa: E402


def _nested(annotation: object) -> list[type[BaseModel]]:
    found = [annotation] + [t for a in typing.get_args(annotation) for t in [a, *_nested(a)]]
    return [t for t in found if inspect.isclass(t) and issubclass(t, BaseModel)]


def size_of(root: type[BaseModel]) -> dict[str, int]:
    """Models reachable from ``root``, their fields, the deepest nesting of models, and the
    field and model validators (pydantic's own record of them)."""
    depth: dict[type[BaseModel], int] = {}
    todo = [(root, 0)]
    while todo:
        model, level = todo.pop()
        if model in depth:
            continue
        depth[model] = level
        todo += [(m, level + 1) for f in model.model_fields.values() for m in _nested(f.annotation)]
    decorators = [m.__pydantic_decorators__ for m in depth]
    return {"models": len(depth), "fields": sum(len(m.model_fields) for m in depth),
            "depth": max(depth.values()),
            "field_validators": sum(len(d.field_validators) for d in decorators),
            "model_validators": sum(len(d.model_validators) for d in decorators)}


def test_the_floor_model_is_the_size_of_the_scene() -> None:
    ours = size_of(Scene)
    assert size_of(floor_scene.FloorScene) == ours
    assert ours["models"] == 9 and ours["fields"] == 64  # as counted in bench/floor_scene.py's docstring
    assert set(floor_scene.MODELS) == set(_walk_models(floor_scene.FloorScene))


def _walk_models(root: type[BaseModel]) -> set[type[BaseModel]]:
    out = {root}
    for f in root.model_fields.values():
        for m in _nested(f.annotation):
            out |= _walk_models(m)
    return out


def test_the_scene_facet_render_builds_validates() -> None:
    scene = floor_scene.FloorScene.model_validate_json(json.dumps(floor_scene.scene_for(512)))
    assert (scene.output.width, scene.output.height) == (512, 512)
    assert scene.camera.azimuth == 45.0
    assert scene.material.ka == 0.15 and scene.lights[0].direction == (-0.4, 0.6, 0.7)
    # the same document is a valid Facet scene with the same size
    assert Scene.model_validate_json(json.dumps(floor_scene.scene_for(512))).output.width == 512


@pytest.mark.parametrize(("document", "field"), [
    ({"output": {"width": 0}}, "output.width"),
    ({"material": {"kd": 1.5}}, "material.kd"),
    ({"lights": [{"type": "directional", "direction": [0, 0, 0]}]}, "lights.0.directional"),
    ({"camera": {"fov": 200}}, "camera.fov"),
    ({"output": {"format": "png", "quality": 80}}, "output.quality"),
    ({"colour": 1}, "colour"),
])
def test_a_bad_scene_is_refused_naming_the_field(document: dict, field: str) -> None:
    with pytest.raises(pydantic.ValidationError) as caught:
        floor_scene.FloorScene.model_validate_json(json.dumps(document))
    assert field in str(caught.value)


def test_floor_validate_draws_the_plain_floors_picture_and_stops_on_a_bad_scene(tmp_path: Path) -> None:
    sys.path.insert(0, str(BENCH / "peers"))
    import _common as common

    v, f = common.icosphere(2)
    mesh = tmp_path / "ico.stl"
    common.write_stl(mesh, v, f)
    pictures = []
    for flags in ([], ["--validate"]):
        out = tmp_path / f"out{len(flags)}.png"
        run = subprocess.run([sys.executable, str(BENCH / "floor.py"), *flags, "thumb", "--mesh", str(mesh),
                              "--size", "64", "--out", str(out)], capture_output=True, text=True, timeout=120)
        assert run.returncode == 0, run.stderr
        pictures.append(out.read_bytes())
    assert pictures[0] == pictures[1]  # the validated defaults are the floor's constants
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"output": {"width": 0}}))
    run = subprocess.run([sys.executable, str(BENCH / "floor.py"), "--validate", "--scene", str(bad), "thumb",
                          "--mesh", str(mesh), "--size", "64", "--out", str(tmp_path / "x.png")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert "the scene does not validate" in run.stderr and "output.width" in run.stderr
    assert not (tmp_path / "x.png").exists()
