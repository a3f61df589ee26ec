"""The OpenAPI document as clients see it, from a real ``facet serve``: openapi-spec-validator
accepts it, and a client generated from it by openapi-python-client (with the config the
repository ships, clients/openapi-python-client.yaml) drops nothing and works: it uploads a mesh,
renders it, reads its info and gets images, which equal what the server sends to plain httpx."""

from __future__ import annotations

import importlib
import io
import subprocess
import sys
from pathlib import Path

import pytest
import trimesh
from openapi_spec_validator import validate
from PIL import Image

from tests.server import ROOT, Server

TOKEN = "openapi-test-token"
CONFIG = ROOT / "clients" / "openapi-python-client.yaml"
OPERATIONS = {
    "render", "render_sheet", "render_builtin", "upload_mesh", "list_meshes", "mesh_info", "health", "ready",
    "metrics",
}
GENERATOR = Path(sys.executable).with_name("openapi-python-client")
DROPPED = ("will not be generated", "will be omitted", "WARNING")  # what the generator prints when it drops
SMALL = {"output": {"width": 40, "height": 32, "samples": 1}}


@pytest.fixture(scope="module")
def server():
    # uploads are listed with a token only when FACET_LIST_UPLOADS says so (the client lists one)
    with Server({"FACET_WORKERS": "1", "FACET_API_TOKEN": TOKEN, "FACET_LIST_UPLOADS": "true"}) as running:
        yield running


@pytest.fixture(scope="module")
def spec(server) -> dict:
    with server.client() as client:
        response = client.get("/openapi.json")
    assert response.status_code == 200
    return dict(response.json())


def test_the_served_document_is_valid_openapi_31(spec):
    assert spec["openapi"].startswith("3.1")
    validate(spec)  # raises on duplicate operation ids, unresolved path parameters, bad schemas


def test_operation_ids_are_named_by_route_and_head_is_left_out(spec):
    operations = [(path, method, op) for path, item in spec["paths"].items() for method, op in item.items()]
    ids = [op["operationId"] for _, _, op in operations]
    assert sorted(ids) == sorted(OPERATIONS)  # each once
    assert "head" not in {method for _, method, _ in operations}
    for path, _, op in operations:  # every {param} of a path is declared as a path parameter
        declared = {p["name"] for p in op.get("parameters", []) if p["in"] == "path"}
        assert declared == {part[1:-1] for part in path.split("/") if part.startswith("{")}, path


def test_image_responses_are_binary_in_every_format_and_errors_use_the_error_model(spec):
    render = spec["paths"]["/v1/render/{mesh}"]["get"]["responses"]
    content = render["200"]["content"]
    assert set(content) == {"image/png", "image/webp", "image/avif", "image/jpeg"}
    assert all(c["schema"] == {"type": "string", "format": "binary"} for c in content.values())
    assert {"ETag", "Vary"} <= set(render["200"]["headers"])
    for status in ("404", "406", "422", "503"):
        assert render[status]["content"]["application/json"]["schema"]["$ref"].endswith("/ErrorBody")


def _generate(server: Server, out: Path) -> str:
    """Run the generator on the served document into ``out``; its output (stdout and stderr)."""
    command = [str(GENERATOR), "generate", "--url", f"{server.url}/openapi.json", "--config", str(CONFIG),
               "--output-path", str(out)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    printed = done.stdout + done.stderr
    assert done.returncode == 0, printed
    return printed


def _cube_stl(tmp_path: Path) -> bytes:
    path = tmp_path / "cube.stl"
    trimesh.creation.box().export(path)
    return path.read_bytes()


def test_generated_python_client_drops_nothing_and_renders(server, tmp_path, monkeypatch):
    printed = _generate(server, tmp_path / "facet-client")
    for words in DROPPED:
        assert words not in printed, printed
    package = tmp_path / "facet-client" / "facet_client"
    for operation in OPERATIONS:  # one module per operation, under its tag
        assert list(package.glob(f"api/*/{operation}.py")), operation
    for operation in ("render", "render_sheet", "render_builtin"):  # the image is read as a file
        code = (package / "api" / "render" / f"{operation}.py").read_text()
        assert "response_200 = File(" in code and "ErrorBody.from_dict" in code, operation
    monkeypatch.syspath_prepend(str(tmp_path / "facet-client"))
    for name in [m for m in sys.modules if m == "facet_client" or m.startswith("facet_client.")]:
        monkeypatch.delitem(sys.modules, name)
    client_module = importlib.import_module("facet_client")
    models = importlib.import_module("facet_client.models")
    types = importlib.import_module("facet_client.types")
    client = client_module.AuthenticatedClient(base_url=server.url, token=TOKEN, timeout=120.0)
    stl = _cube_stl(tmp_path)

    upload = importlib.import_module("facet_client.api.meshes.upload_mesh").sync(
        client=client, body=models.UploadMeshBody(mesh=types.File(io.BytesIO(stl), "cube.stl")))
    assert isinstance(upload, models.MeshInfo), upload
    assert upload.triangles == 12 and upload.format_ == "stl" and len(upload.hash_) == 64

    info = importlib.import_module("facet_client.api.meshes.mesh_info").sync(upload.hash_, client=client)
    assert isinstance(info, models.MeshInfo) and info.hash_ == upload.hash_ and info.bytes_ == len(stl)
    listed = importlib.import_module("facet_client.api.meshes.list_meshes").sync(client=client)
    assert upload.hash_ in [u.hash_ for u in listed.uploaded] and "cube" in [b.name for b in listed.builtin]

    scene = models.Scene.from_dict(SMALL)
    rendered = importlib.import_module("facet_client.api.render.render").sync_detailed(
        client=client, body=models.RenderRequest(mesh=upload.hash_, scene=scene))
    assert rendered.status_code == 200 and rendered.headers["content-type"] == "image/png"
    with Image.open(io.BytesIO(rendered.parsed.payload.read())) as image:
        assert image.size == (40, 32)
    with server.client() as plain:  # the generated client sends what a hand-written request sends
        by_hand = plain.post("/v1/render", json={"mesh": upload.hash_, "scene": SMALL})
    assert rendered.content == by_hand.content

    webp = importlib.import_module("facet_client.api.render.render_builtin").sync_detailed(
        "cube", client=client, width="40", height="32", samples="1", format_="webp")
    assert webp.status_code == 200 and webp.headers["content-type"] == "image/webp"
    with Image.open(io.BytesIO(webp.parsed.payload.read())) as image:
        assert (image.format, image.size) == ("WEBP", (40, 32))
