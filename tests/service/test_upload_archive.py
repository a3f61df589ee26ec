"""Archives and extra parts over HTTP (issue 20 items 4 and 5), against a real server: a zipped
OBJ + MTL (+ texture) renders exactly as its parts uploaded one by one; a zip of two meshes needs
``entry`` (a form field or a query parameter; without: a 422 listing both); ``-F mtl=@model.mtl``
is matched by its file name and keeps the material; a part the mesh does not refer to is a 422
naming it; every archive attack of the corpus is a 4xx."""

from __future__ import annotations

import json

import pytest

from tests.hostile.archives import ARCHIVES
from tests.mesh.test_archive import TEXTURED_MTL, PNG_1x1, model_zip, two_mesh_zip
from tests.server import Server
from tests.service.test_upload_siblings import FLAT, MTL, OBJ, _colours, quad_gltf

SCENE = {"scene": json.dumps(FLAT)}
RED_BLUE = {(255, 0, 0), (0, 0, 255)}


@pytest.fixture(scope="module")
def server():
    with Server({"FACET_WORKERS": "1"}) as running:
        yield running


def test_a_zip_renders_as_its_files_do(server) -> None:
    with server.client() as client:
        zipped = client.post("/v1/render", files={"mesh": ("model.zip", model_zip())}, data=SCENE)
        parts = client.post("/v1/render", data=SCENE,
                            files={"mesh": ("parts.obj", OBJ), "parts.mtl": ("parts.mtl", TEXTURED_MTL),
                                   "tex/red.png": ("red.png", PNG_1x1)})  # the files the zip holds
        assert (zipped.status_code, parts.status_code) == (200, 200), zipped.text
        assert zipped.content == parts.content and _colours(zipped.content) == RED_BLUE
        assert zipped.headers["etag"] == parts.headers["etag"]  # one content hash: what was read
        uploaded = client.post("/v1/meshes", files={"mesh": ("model.zip", model_zip())})
        assert uploaded.status_code == 201 and uploaded.json()["format"] == "obj"
        assert uploaded.json()["hash"] == zipped.headers["x-mesh-hash"]


def test_a_zip_of_two_meshes_needs_an_entry(server) -> None:
    with server.client() as client:
        files = {"mesh": ("two.zip", two_mesh_zip())}
        reply = client.post("/v1/render", files=files, data=SCENE)
        body = reply.json()
        assert (reply.status_code, body["field"]) == (422, "entry")
        assert "model/parts.obj" in body["message"] and "q/quad.gltf" in body["message"]
        by_field = client.post("/v1/render", files=files, data={**SCENE, "entry": "q/quad.gltf"})
        assert by_field.status_code == 200 and _colours(by_field.content) == {(255, 0, 0), (0, 255, 0)}
        by_query = client.post("/v1/render?entry=model/parts.obj", files=files, data=SCENE)
        assert by_query.status_code == 200 and _colours(by_query.content) == RED_BLUE
        upload = client.post("/v1/meshes", files=files, data={"entry": "q/quad.gltf"})
        assert upload.status_code == 201 and upload.json()["name"] == "quad"
        wrong = client.post("/v1/render", files={"mesh": ("parts.obj", OBJ)}, data={**SCENE, "entry": "a"})
        assert (wrong.status_code, wrong.json()["field"]) == (422, "entry")
        beside = client.post("/v1/render", data=SCENE,
                             files={**files, "parts.mtl": ("parts.mtl", MTL)})
        assert beside.status_code == 422 and "parts.mtl" in beside.json()["message"]


def test_a_part_is_matched_by_field_name_or_file_name(server) -> None:
    with server.client() as client:
        by_filename = client.post("/v1/render", data=SCENE,
                                  files={"mesh": ("quad.obj", OBJ), "mtl": ("parts.mtl", MTL)})
        assert by_filename.status_code == 200 and _colours(by_filename.content) == RED_BLUE
        assert "x-mesh-notes" not in by_filename.headers
        by_field = client.post("/v1/render", data=SCENE,
                               files={"mesh": ("quad.obj", OBJ), "parts.mtl": ("upload.bin", MTL)})
        assert by_field.status_code == 200 and _colours(by_field.content) == RED_BLUE
        gltf, data = quad_gltf("quad.bin")
        buffer = client.post("/v1/render", data=SCENE,
                             files={"mesh": ("quad.gltf", gltf), "buffer": ("quad.bin", data)})
        assert buffer.status_code == 200 and _colours(buffer.content) == {(255, 0, 0), (0, 255, 0)}
        spaced, _ = quad_gltf("my%20quad.bin")  # a URI, percent-encoded: the part by either spelling
        for files in ({"my%20quad.bin": ("blob", data)}, {"buffer": ("my quad.bin", data)}):
            reply = client.post("/v1/render", data=SCENE, files={"mesh": ("quad.gltf", spaced), **files})
            assert reply.status_code == 200 and _colours(reply.content) == {(255, 0, 0), (0, 255, 0)}


def test_an_unreferenced_part_is_a_422_naming_it(server) -> None:
    with server.client() as client:
        reply = client.post("/v1/render", data=SCENE, files={
            "mesh": ("quad.obj", OBJ), "mtl": ("parts.mtl", MTL), "extra": ("notes.txt", b"hello")})
        body = reply.json()
        assert (reply.status_code, body["field"]) == (422, "extra")
        assert "notes.txt" in body["message"] and "parts.mtl" in body["message"]
        plain = OBJ.replace(b"mtllib parts.mtl\n", b"")  # names no file at all
        alone = client.post("/v1/meshes", files={"mesh": ("quad.obj", plain), "x": ("x.mtl", MTL)})
        assert alone.status_code == 422 and "'x'" in alone.json()["message"]


@pytest.mark.parametrize("name", sorted(ARCHIVES))
def test_every_archive_attack_is_a_4xx(server, name) -> None:
    build, status, reason, _what = ARCHIVES[name]
    with server.client() as client:
        reply = client.post("/v1/render", files={"mesh": (name, build())}, data=SCENE)
        assert (reply.status_code, reason in reply.json()["message"]) == (status, True), reply.text
