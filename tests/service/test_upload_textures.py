"""Textured uploads over HTTP (issue 20): an OBJ with its MTL and its map_Kd image as further
multipart parts named as the MTL names it, and a self-contained GLB, render their texture (the
four corners of tests/textured_files.py, upright); a texture that is not sent or not an image
leaves the factor colour with a note in X-Mesh-Notes, never a 5xx."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
from PIL import Image

from tests.server import Server
from tests.textured_files import CORNERS, image_bytes, quad_glb, quad_obj

# ambient only, Ka = 1, head on: every pixel is its texel (linear 1 -> level 255)
FLAT = {"lights": [], "material": {"ka": 1.0}, "camera": {"azimuth": 0, "elevation": 0, "zoom": 1.3},
        "output": {"width": 64, "height": 64, "samples": 1}}
NEAREST = {"magFilter": 9728, "minFilter": 9728, "wrapS": 33071, "wrapT": 33071}


@pytest.fixture(scope="module")
def server():
    with Server({"FACET_WORKERS": "1"}) as running:
        yield running


def _corners(png: bytes) -> list[tuple[int, ...]]:
    """The colours at the centres of the quad's four corner texels: top-left, top-right,
    bottom-left, bottom-right."""
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
    rows, cols = np.nonzero(rgb.any(axis=2))
    top, bottom, left, right = rows.min(), rows.max(), cols.min(), cols.max()
    out = []
    for fy, fx in ((1 / 8, 1 / 8), (1 / 8, 7 / 8), (7 / 8, 1 / 8), (7 / 8, 7 / 8)):
        pixel = rgb[int(top + fy * (bottom - top)), int(left + fx * (right - left))]
        out.append(tuple(int(c) for c in pixel))
    return out


def _near(actual: list[tuple[int, ...]], expected: list[tuple[int, ...]], levels: int) -> bool:
    return bool(np.abs(np.array(actual) - np.array(expected)).max() <= levels)


UPRIGHT = [(255, 0, 0), (0, 255, 0), (0, 0, 255), (255, 255, 0)]


def test_obj_mtl_and_texture_parts_render_the_texture(server) -> None:
    obj, mtl = quad_obj("map_Kd fuze uv.png")
    with server.client() as client:
        files = {"mesh": ("quad.obj", obj), "quad.mtl": ("quad.mtl", mtl),
                 "fuze uv.png": ("fuze uv.png", image_bytes(CORNERS))}
        reply = client.post("/v1/render", files=files, data={"scene": json.dumps(FLAT)})
        assert reply.status_code == 200 and "+tex+" in reply.headers["x-variant"]
        assert _near(_corners(reply.content), UPRIGHT, 24)  # linear filtering a pixel off the centre
        assert "x-mesh-notes" not in reply.headers
        without = client.post("/v1/render", files={k: files[k] for k in ("mesh", "quad.mtl")},
                              data={"scene": json.dumps(FLAT)})
        assert without.status_code == 200 and "+tex" not in without.headers["x-variant"]
        assert "fuze uv.png" in without.headers["x-mesh-notes"]
        broken = {**files, "fuze uv.png": ("fuze uv.png", b"%!PS-Adobe-3.0 EPSF-3.0\n")}  # an EPS named .png
        refused = client.post("/v1/render", files=broken, data={"scene": json.dumps(FLAT)})
        assert refused.status_code == 200 and "not a PNG, JPEG or WebP" in refused.headers["x-mesh-notes"]


def test_a_glb_with_its_image_renders_upright(server) -> None:
    with server.client() as client:
        files = {"mesh": ("quad.glb", quad_glb(image_bytes(CORNERS), sampler=NEAREST))}
        reply = client.post("/v1/render", files=files, data={"scene": json.dumps(FLAT)})
        assert reply.status_code == 200 and "+tex+" in reply.headers["x-variant"]
        assert _near(_corners(reply.content), UPRIGHT, 2)
