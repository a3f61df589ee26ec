"""The forged-upload collision of issue 19 item 4, through a real server: uploading
``Y = X ‖ old-framing(parts.mtl)`` first must not make a later upload of X with its MTL resolve to
Y's entry (before the fix both hashed alike and X rendered in Y's colours)."""

from __future__ import annotations

import json

import pytest

from app.mesh import content_digest
from tests.mesh.test_content_hash import old_content_digest, old_sibling_framing
from tests.server import Server
from tests.service.test_upload_siblings import FLAT, MTL, OBJ, _colours


@pytest.fixture(scope="module")
def server():
    with Server({"FACET_WORKERS": "1"}) as running:
        yield running


def test_a_forged_upload_does_not_capture_the_mesh_with_its_mtl(server) -> None:
    forged = OBJ + old_sibling_framing("parts.mtl", MTL)
    assert old_content_digest(forged, {}) == old_content_digest(OBJ, {"parts.mtl": MTL})  # the old trap
    with server.client() as client:
        first = client.post("/v1/meshes", files={"mesh": ("quad.obj", forged)})
        assert first.status_code == 201, first.text
        assert first.json()["hash"] == content_digest(forged)
        files = {"mesh": ("quad.obj", OBJ), "parts.mtl": ("parts.mtl", MTL)}
        reply = client.post("/v1/render", files=files, data={"scene": json.dumps(FLAT)})
        assert reply.status_code == 200, reply.text
        assert reply.headers["x-mesh-hash"] == content_digest(OBJ, {"parts.mtl": MTL}) != first.json()["hash"]
        assert _colours(reply.content) == {(255, 0, 0), (0, 0, 255)}  # X's own colours, not Y's
        forged_render = client.post("/v1/render", json={"mesh": first.json()["hash"], "scene": FLAT})
        assert forged_render.status_code == 200 and len(_colours(forged_render.content)) == 1  # no MTL
        assert forged_render.headers["etag"] != reply.headers["etag"]
