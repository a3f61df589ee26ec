"""Fuzzing, bounded for CI (scripts/fuzz runs the same targets for as long as it is given):

- the mesh loaders: valid files of every format, mutated (bytes flipped, inserted, deleted,
  duplicated, numbers replaced by huge, negative or non-finite ones, truncated): ``load_mesh`` returns
  a valid Mesh or raises MeshError, nothing else, and never opens a file or a connection;
- the scene schema: arbitrary JSON, and valid scenes with one value replaced by arbitrary JSON:
  a Scene (whose canonical JSON parses back to itself) or a pydantic ValidationError;
- the HTTP API with Schemathesis against the server's own /openapi.json: no 5xx, and every
  response's status, content type, headers and JSON body conform to the document.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
import schemathesis
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError
from schemathesis import checks as sc

from app.mesh import MeshError, load_mesh, sandbox
from app.scene import Scene, parse_scene
from tests.server import Server

FORMATS = ("stl", "obj", "ply", "off", "glb", "gltf")


def seed_files() -> dict[str, bytes]:
    """One small valid file per format (an icosphere; PLY with normals, STL binary and ASCII)."""
    mesh = trimesh.creation.icosphere(1)
    out: dict[str, bytes] = {}
    for kind in FORMATS:
        data = mesh.export(file_type=kind, **({"embed_buffers": True} if kind == "gltf" else {}))
        data = data["model.gltf"] if isinstance(data, dict) else data
        out[kind] = data.encode() if isinstance(data, str) else data
    out["stl-ascii"] = trimesh.exchange.stl.export_stl_ascii(mesh).encode()
    return out


SEEDS = seed_files()
NUMBERS = [b"-1", b"0", b"4294967295", b"2147483648", b"1e308", b"nan", b"-inf", b"99999999999", b"3.5"]


@st.composite
def mutated(draw: st.DrawFn) -> tuple[str, bytes]:
    name = draw(st.sampled_from(sorted(SEEDS)))
    data = bytearray(SEEDS[name])
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["flip", "insert", "delete", "duplicate", "number", "truncate"]))
        at = draw(st.integers(0, max(0, len(data) - 1)))
        if op == "flip" and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del data[at : at + draw(st.integers(1, 64))]
        elif op == "duplicate":
            data[at:at] = data[at : at + draw(st.integers(1, 256))]
        elif op == "number":
            start = next((i for i in range(at, len(data)) if chr(data[i]).isdigit()), at)
            end = start
            while end < len(data) and chr(data[end]) in "0123456789.e-":
                end += 1
            data[start:end] = draw(st.sampled_from(NUMBERS))
        else:
            del data[at:]
    return name.split("-")[0], bytes(data)


def check_load(kind: str, data: bytes) -> None:
    """The property every loader input must have (also scripts/fuzz's target)."""
    with sandbox.guard() as guard:
        try:
            mesh = load_mesh(data, kind, max_triangles=200_000)
        except MeshError as exc:
            assert 400 <= exc.status < 500 and exc.message and "\n" not in exc.message
            mesh = None
    assert guard.violations == []
    if mesh is not None:
        assert np.isfinite(mesh.vertices).all() and mesh.radius > 0
        assert mesh.faces.min() >= 0 and mesh.faces.max() < len(mesh.vertices)
        assert np.abs(mesh.vertices).max() <= 1.0 + 1e-9


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated())
def test_mutated_mesh_files_load_or_raise_mesh_error(case: tuple[str, bytes]):
    check_load(*case)


@pytest.mark.parametrize("name", sorted(SEEDS))
def test_seeds_are_valid(name):
    assert load_mesh(SEEDS[name], name.split("-")[0]).triangle_count == 80


# ---------------------------------------------------------------------------------- the scene schema

JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


def check_scene(text: str | bytes) -> None:
    try:
        scene = parse_scene(text)
    except ValidationError:
        return
    assert parse_scene(scene.canonical_json()) == scene


@settings(max_examples=300, deadline=None)
@given(JSON)
def test_arbitrary_json_is_a_scene_or_a_validation_error(value: Any):
    check_scene(json.dumps(value))


def _leaves(node: Any, path: tuple = ()) -> list[tuple]:
    if isinstance(node, dict):
        return [p for k, v in node.items() for p in _leaves(v, (*path, k))] or [path]
    if isinstance(node, list):
        return [p for i, v in enumerate(node) for p in _leaves(v, (*path, i))] or [path]
    return [path]


VALID = Scene.model_validate(
    {"lights": [{"type": "point", "position": [1, 2, 3]}, {"type": "directional", "direction": [0, 0, 1]}],
     "depth_cue": {"s_back": 0.3}, "camera": {"eye": [0, 0, 4], "target": [0, 0, 0]}}
).model_dump(mode="json")


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(_leaves(VALID)), JSON | st.sampled_from([1e308, -1e308, 0, -1, 2**64, "NaN"]))
def test_a_valid_scene_with_one_value_replaced(path: tuple, value: Any):
    scene = json.loads(json.dumps(VALID))
    node = scene
    for key in path[:-1]:
        node = node[key]
    if path:
        node[path[-1]] = value
    check_scene(json.dumps(scene))


def test_scene_json_with_nan_or_infinity_is_refused():
    for text in ('{"ambient": NaN}', '{"ambient": Infinity}', '{"material": {"m": -Infinity}}'):
        with pytest.raises(ValidationError):
            parse_scene(text)


# ----------------------------------------------------------------------------------- the HTTP API

API_LIMITS = {
    "FACET_WORKERS": "1",
    "FACET_ACCESS_LOG": "false",
    "FACET_MAX_PIXELS": str(96 * 96),
    "FACET_MAX_SAMPLES": "2",
    "FACET_MAX_LIGHTS": "4",
    "FACET_MAX_SHEET_TILES": "4",
    "FACET_MAX_BODY_BYTES": "200000",
}


@pytest.fixture(scope="module")
def api_server():
    with Server(API_LIMITS) as running:
        yield running


@pytest.fixture(scope="module")
def api_schema(api_server):
    return schemathesis.openapi.from_url(f"{api_server.url}/openapi.json")


CHECKS = [
    sc.not_a_server_error,
    sc.status_code_conformance,
    sc.content_type_conformance,
    sc.response_headers_conformance,
    sc.response_schema_conformance,
]


def test_api_conforms_to_its_openapi_document(api_schema):
    # schemathesis's pytest plugin does not load under this pytest; its Python API does the same:
    # one Hypothesis run per operation, each case sent to the server and checked
    failures: dict[str, str] = {}
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 8
    for operation in operations:

        @settings(max_examples=25, deadline=None, database=None, suppress_health_check=list(HealthCheck))
        @given(operation.as_strategy())
        def run(case: Any) -> None:
            case.call_and_validate(checks=CHECKS, timeout=60)

        try:
            run()
        except Exception as exc:  # collect every operation's first failure, then report them all
            failures[operation.label] = str(exc)[:2000]
    assert failures == {}
