"""Uploads with the files they name (issue 14 item 3): over HTTP nothing is ever opened by name;
an OBJ's MTL and a glTF's buffers come as further multipart parts named as the mesh refers to
them. The file's colours render; a missing MTL is a note (X-Mesh-Notes), a missing buffer a 422
naming it; the parts are listed by GET /v1/meshes/{hash}."""

from __future__ import annotations

import base64
import io
import json
import struct

import numpy as np
import pytest
from PIL import Image

from app.mesh import content_digest
from tests.server import Server

OBJ = b"mtllib parts.mtl\nv -1 -1 0\nv 0 -1 0\nv -1 1 0\nv 0 1 0\nv 1 -1 0\nv 1 1 0\n" \
      b"usemtl red\nf 1 2 3\nf 2 4 3\nusemtl blue\nf 2 5 4\nf 5 6 4\n"
MTL = b"newmtl red\nKa 1 0 0\nKd 1 0 0\nKs 0 0 0\nnewmtl blue\nKa 0 0 1\nKd 0 0 1\nKs 0 0 0\n"
# ambient only, Ka = 1: every pixel is its part's Od (linear 1 -> level 255)
FLAT = {"lights": [], "material": {"ka": 1.0}, "camera": {"azimuth": 0, "elevation": 0},
        "output": {"width": 64, "height": 64, "samples": 1}}


def quad_gltf(uri: str) -> tuple[bytes, bytes]:
    """A glTF quad in two primitives (red and green baseColorFactor) whose buffer is ``uri``."""
    positions = np.array([[-1, -1, 0], [0, -1, 0], [-1, 1, 0], [0, 1, 0], [1, -1, 0], [1, 1, 0]], np.float32)
    indices = np.array([0, 1, 2, 1, 3, 2, 1, 4, 3, 4, 5, 3], np.uint16)
    data = positions.tobytes() + indices.tobytes()
    document = {
        "asset": {"version": "2.0"},
        "buffers": [{"uri": uri, "byteLength": len(data)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 72},
                        {"buffer": 0, "byteOffset": 72, "byteLength": 24}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 6, "type": "VEC3",
             "min": [-1, -1, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "byteOffset": 0, "componentType": 5123, "count": 6, "type": "SCALAR"},
            {"bufferView": 1, "byteOffset": 12, "componentType": 5123, "count": 6, "type": "SCALAR"},
        ],
        "materials": [{"name": "red", "pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 1]}},
                      {"name": "green", "pbrMetallicRoughness": {"baseColorFactor": [0, 1, 0, 1]}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0},
                                   {"attributes": {"POSITION": 0}, "indices": 2, "material": 1}]}],
        "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0,
    }
    return json.dumps(document).encode(), data


@pytest.fixture(scope="module")
def server():
    with Server({"FACET_WORKERS": "1"}) as running:
        yield running


def _colours(png: bytes) -> set[tuple[int, int, int]]:
    pixels = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3)
    return {tuple(int(c) for c in p) for p in pixels if p.any()}


def test_obj_with_its_mtl_part_renders_the_file_colours(server) -> None:
    with server.client() as client:
        files = {"mesh": ("quad.obj", OBJ), "parts.mtl": ("parts.mtl", MTL)}
        reply = client.post("/v1/render", files=files, data={"scene": json.dumps(FLAT)})
        assert reply.status_code == 200
        assert _colours(reply.content) == {(255, 0, 0), (0, 0, 255)}
        assert "+parts" in reply.headers["x-variant"]
        digest = content_digest(OBJ, {"parts.mtl": MTL})
        assert reply.headers["x-mesh-hash"] == digest  # the mesh and its MTL, hashed together
        info = client.get(f"/v1/meshes/{digest}").json()
        assert {p["name"]: p["diffuse_color"] for p in info["parts"]} == {"red": [1, 0, 0], "blue": [0, 0, 1]}
        again = client.post("/v1/render", json={"mesh": digest, "scene": FLAT})  # by hash, siblings kept
        assert again.status_code == 200 and _colours(again.content) == {(255, 0, 0), (0, 0, 255)}
        scene_only = {**FLAT, "material": {"ka": 1.0, "source": "scene", "diffuse_color": [0.5, 0.5, 0.5]}}
        grey = client.post("/v1/render", json={"mesh": digest, "scene": scene_only})
        assert _colours(grey.content) == {(128, 128, 128)} and "+parts" not in grey.headers["x-variant"]


def test_obj_without_its_mtl_renders_with_a_note(server) -> None:
    with server.client() as client:
        reply = client.post("/v1/render", files={"mesh": ("quad.obj", OBJ)}, data={"scene": json.dumps(FLAT)})
        assert reply.status_code == 200
        assert "parts.mtl" in reply.headers["x-mesh-notes"]
        assert len(_colours(reply.content)) == 1  # the scene's material everywhere


def test_gltf_with_its_buffer_part(server) -> None:
    gltf, data = quad_gltf("quad.bin")
    with server.client() as client:
        files = {"mesh": ("quad.gltf", gltf), "quad.bin": ("quad.bin", data)}
        reply = client.post("/v1/render", files=files, data={"scene": json.dumps(FLAT)})
        assert reply.status_code == 200
        assert _colours(reply.content) == {(255, 0, 0), (0, 255, 0)}
        alone = {"mesh": ("quad.gltf", gltf)}
        missing = client.post("/v1/render", files=alone, data={"scene": json.dumps(FLAT)})
        assert missing.status_code == 422 and "quad.bin" in missing.json()["message"]
        inline, _ = quad_gltf("data:application/octet-stream;base64," + base64.b64encode(data).decode())
        self_contained = client.post("/v1/render", files={"mesh": ("quad.gltf", inline)},
                                     data={"scene": json.dumps(FLAT)})
        assert self_contained.status_code == 200 and len(_colours(self_contained.content)) == 2


def test_names_that_leave_the_upload_are_never_opened(server) -> None:
    """A buffer named ../../etc/passwd matches no part and is refused by the name rule; a part
    named like a path is just a name in a dict."""
    gltf, data = quad_gltf("../../etc/passwd")
    with server.client() as client:
        files = {"mesh": ("quad.gltf", gltf), "../../etc/passwd": ("passwd", data)}
        reply = client.post("/v1/render", files=files, data={"scene": json.dumps(FLAT)})
        assert reply.status_code == 422 and "passwd" in reply.json()["message"]
        blocked = client.get("/metrics").text
        assert 'facet_sandbox_blocked_total{event="open"}' not in blocked  # no parser tried to open it


def test_an_unpadded_glb_renders(server) -> None:
    """A GLB whose JSON chunk length is not a multiple of 4 (some exporters write it; trimesh reads it)."""
    gltf, data = quad_gltf("")
    document = json.loads(gltf)
    del document["buffers"][0]["uri"]
    text = json.dumps(document).encode()
    while len(text) % 4 == 0:  # a JSON chunk whose length is not a multiple of 4, on purpose
        text += b" "
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(data), b"BIN\0") + data
    glb = struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body
    with server.client() as client:
        reply = client.post("/v1/render", files={"mesh": ("quad.glb", glb)}, data={"scene": json.dumps(FLAT)})
        assert reply.status_code == 200 and _colours(reply.content) == {(255, 0, 0), (0, 255, 0)}
