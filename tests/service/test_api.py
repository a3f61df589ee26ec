"""The HTTP API against a real uvicorn server (``facet serve`` on 127.0.0.1, a free port, 2
workers, a bearer token and small limits), talked to with httpx. Images must equal the
in-process ``render_png`` of the same scene and mesh byte for byte."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest
import trimesh

from app.cli.serve import bind_refusal, is_loopback
from app.image.png import decode_png
from app.mesh import builtin_names, content_digest, load_builtin, load_mesh
from app.pipeline import render_png
from app.scene import Scene
from tests.server import ROOT, Server, serve_env

TOKEN = "test-token-7f3a"
LIMITS = {
    "FACET_WORKERS": "2",
    "FACET_API_TOKEN": TOKEN,
    "FACET_LIST_UPLOADS": "true",  # with a token, uploads are listed only when this says so
    "FACET_MAX_BODY_BYTES": "6000000",
    "FACET_MAX_PIXELS": str(512 * 512),
    "FACET_MAX_LIGHTS": "8",
    "FACET_MAX_SAMPLES": "4",
    "FACET_MAX_TRIANGLES": "100000",
}
SMALL = {"output": {"width": 64, "height": 48, "samples": 1}}


@pytest.fixture(scope="module")
def server():
    with Server(LIMITS) as running:
        yield running


@pytest.fixture(scope="module")
def client(server):
    with server.client() as c:
        yield c


def local_png(renderer, scene: Scene | dict, mesh) -> bytes:
    scene = scene if isinstance(scene, Scene) else Scene.model_validate(scene)
    return render_png(renderer, scene, mesh).png


def assert_png(response, width: int, height: int) -> np.ndarray:
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/png"
    pixels = decode_png(response.content)
    assert pixels.shape[:2] == (height, width)
    return pixels


def assert_error(response, status: int, field: str | None, words: str) -> None:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith("application/json")
    body = response.json()
    assert body["status"] == status
    assert body["field"] == field
    assert words in body["message"]


# ------------------------------------------------------------------------------------- renders


@pytest.mark.parametrize("name", builtin_names())
def test_get_every_builtin_matches_in_process(client, renderer, name):
    r = client.get(f"/v1/render/{name}", params={"width": 64, "height": 48, "samples": 1, "ks": 0.5, "m": 20})
    assert_png(r, 64, 48)
    expected = local_png(renderer, {"material": {"ks": 0.5, "m": 20}, **SMALL}, load_builtin(name))
    assert r.content == expected
    assert r.headers["x-mesh-hash"] == load_builtin(name).content_hash


def test_get_query_flattening(client, renderer):
    params = {
        "width": 40,
        "height": 40,
        "samples": 2,
        "shading": "gouraud",
        "kd": 0.5,
        "od": "1,0.5,0.25",
        "azimuth": 75,
        "light": ["dir:0,1,1:1,1,1", "point:2,2,2:0.5,0.5,0.5:1,0.1,0"],
        "specular_model": "blinn",
        "normals.weighting": "area",
    }
    r = client.get("/v1/render/teapot", params=params)
    assert_png(r, 40, 40)
    scene = {
        "material": {"kd": 0.5, "diffuse_color": [1, 0.5, 0.25]},
        "output": {"width": 40, "height": 40, "samples": 2},
        "shading": "gouraud",
        "camera": {"azimuth": 75},
        "lights": [
            {"type": "directional", "direction": [0, 1, 1], "color": [1, 1, 1]},
            {"type": "point", "position": [2, 2, 2], "color": [0.5, 0.5, 0.5], "attenuation": [1, 0.1, 0]},
        ],
        "specular_model": "blinn",
        "normals": {"weighting": "area"},
    }
    assert r.content == local_png(renderer, scene, load_builtin("teapot"))
    assert r.headers["x-shading"] == "gouraud"
    assert float(r.headers["x-render-time"]) > 0.0
    assert r.headers["x-variant"].startswith("gouraud")
    assert "max-age=" in r.headers["cache-control"]


def test_post_json_builtin(client, renderer):
    scene = {"material": {"ks": 0.0}, "shading": "flat", **SMALL}
    r = client.post("/v1/render", json={"mesh": "cube", "scene": scene})
    assert_png(r, 64, 48)
    assert r.content == local_png(renderer, scene, load_builtin("cube"))
    assert r.headers["x-shading"] == "flat"


def _export(tmp_path, fmt: str):
    mesh = trimesh.creation.icosphere(subdivisions=2)
    mesh.apply_scale((1.0, 0.6, 0.8))
    path = tmp_path / f"ellipsoid.{fmt}"
    data = mesh.export(file_type=fmt)
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


@pytest.mark.parametrize("fmt", ["stl", "obj", "ply", "off", "glb"])
def test_upload_formats_match_in_process(client, renderer, tmp_path, fmt):
    path = _export(tmp_path, fmt)
    data = path.read_bytes()
    scene = {"camera": {"elevation": 35}, **SMALL}
    r = client.post("/v1/render", files={"mesh": (path.name, data)}, data={"scene": json.dumps(scene)})
    assert_png(r, 64, 48)
    assert r.content == local_png(renderer, scene, load_mesh(path))
    digest = content_digest(data)
    assert r.headers["x-mesh-hash"] == digest
    # the upload is now known by its hash: same image, same ETag, no new upload
    again = client.post("/v1/render", json={"mesh": digest, "scene": scene})
    assert again.content == r.content
    assert again.headers["etag"] == r.headers["etag"]
    listed = {m["hash"]: m for m in client.get("/v1/meshes").json()["uploaded"]}
    assert listed[digest]["triangles"] == load_mesh(path).triangle_count


def test_upload_only_then_get_by_hash(client, renderer, tmp_path):
    path = _export(tmp_path, "ply")
    r = client.post("/v1/meshes", files={"mesh": ("thing.ply", path.read_bytes())})
    assert r.status_code == 201, r.text
    info = r.json()
    assert info["hash"] == content_digest(path.read_bytes())
    got = client.get(f"/v1/render/{info['hash']}", params={"width": 64, "height": 48, "samples": 1})
    assert got.content == local_png(renderer, SMALL, load_mesh(path))


def test_sheet_tiles_match_in_process(client, renderer):
    request = {
        "mesh": "teapot",
        "scene": SMALL,
        "vary": {"field": "material.m", "values": [1, 3, 11]},
        "columns": 2,
        "gap": 3,
    }
    r = client.post("/v1/render/sheet", json=request)
    sheet = assert_png(r, 2 * 64 + 3, 2 * 48 + 3)
    mesh = load_builtin("teapot")
    for i, m in enumerate([1, 3, 11]):
        y, x = (i // 2) * 51, (i % 2) * 67
        tile = decode_png(local_png(renderer, {"material": {"m": m}, **SMALL}, mesh))
        assert np.array_equal(sheet[y : y + 48, x : x + 64], tile)
    assert not sheet[48:51].any()  # gap rows and the empty fourth cell are background (black)
    assert not sheet[51:, 67:].any()
    turntable = {
        "mesh": "cube",
        "scene": SMALL,
        "variations": [{"camera": {"azimuth": a}} for a in (0, 45, 90, 135)],
    }
    r = client.post("/v1/render/sheet", json=turntable)
    assert_png(r, 2 * 64 + 4, 2 * 48 + 4)
    stl = trimesh.creation.box().export(file_type="stl")  # multipart: an uploaded mesh, the sheet as a part
    sheet_part = json.dumps({k: v for k, v in turntable.items() if k != "mesh"} | {"columns": 4, "gap": 0})
    r = client.post("/v1/render/sheet", files={"mesh": ("box.stl", stl)}, data={"sheet": sheet_part})
    assert_png(r, 4 * 64, 48)
    assert r.headers["x-sheet"] == "4 tiles, 4 columns"


# ------------------------------------------------------------------------------------- caching


def test_etag_and_304(client):
    params = {"width": 32, "height": 32, "samples": 1}
    first = client.get("/v1/render/icosphere3", params=params)
    etag = first.headers["etag"]
    again = client.get("/v1/render/icosphere3", params=params, headers={"If-None-Match": etag})
    assert again.status_code == 304
    assert again.content == b""
    assert again.headers["etag"] == etag
    assert client.get("/v1/render/icosphere3", params={**params, "ks": 0.1}).headers["etag"] != etag
    posted = client.post(
        "/v1/render",
        json={"mesh": "icosphere3", "scene": {"output": params}},
        headers={"If-None-Match": f'W/{etag}, "other"'},
    )
    assert posted.status_code == 304
    metrics = client.get("/metrics").text
    assert 'facet_cache_hits_total{cache="etag"}' in metrics


# ------------------------------------------------------------------------------ limits and input


def test_limits(client, tmp_path):
    assert_error(
        client.get("/v1/render/cube", params={"width": 1024, "height": 1024}), 422, "width", "262144"
    )
    assert_error(client.get("/v1/render/cube", params={"samples": 8}), 422, "samples", "limit is 4")
    lights = [{"type": "directional"}] * 9
    assert_error(
        client.post("/v1/render", json={"mesh": "cube", "scene": {"lights": lights}}),
        422,
        "scene.lights",
        "limit is 8",
    )
    # a binary STL of 100001 triangles (5 MB, under the body limit), refused from its header
    count = 100_001
    tris = np.zeros((count, 12), dtype="<f4")
    tris[:, 3:] = np.random.default_rng(1).random((count, 9))
    stl = (
        b"\0" * 80
        + count.to_bytes(4, "little")
        + np.hstack([tris.view(np.uint8).reshape(count, 48), np.zeros((count, 2), np.uint8)]).tobytes()
    )
    r = client.post("/v1/render", files={"mesh": ("big.stl", stl)})
    assert_error(r, 413, "mesh", "100000")


def test_body_limit_on_content_length_and_on_the_stream(client):
    big = b"x" * 6_500_000
    assert_error(
        client.post("/v1/render", content=big, headers={"content-type": "application/json"}),
        413,
        "body",
        "over the limit",
    )

    def chunks():
        for _ in range(65):
            yield b"y" * 100_000

    r = client.post("/v1/render", content=chunks(), headers={"content-type": "application/json"})
    assert "content-length" not in r.request.headers
    assert_error(r, 413, "body", "over the limit")


def test_bad_input(client):
    assert_error(client.get("/v1/render/nosuchmesh"), 404, "mesh", "unknown mesh")
    for hostile in ("../../etc/passwd", "/etc/passwd", "http://127.0.0.1:1/x.stl", "0" * 64):
        assert_error(client.post("/v1/render", json={"mesh": hostile}), 404, "mesh", "unknown mesh")
    assert_error(
        client.post("/v1/render", content=b"mesh=cube", headers={"content-type": "text/plain"}),
        415,
        "content-type",
        "Content-Type",
    )
    assert_error(
        client.post("/v1/render", files={"mesh": ("m.xyz", b"1 2 3")}), 415, "mesh", "unsupported format"
    )
    two = [("mesh", ("a.stl", bytes(90))), ("mesh", ("b.stl", bytes(90)))]
    assert_error(client.post("/v1/render", files=two), 422, "mesh", "more than once")
    assert_error(client.post("/v1/render", files={"mesh": ("m.stl", bytes(90))}), 422, "mesh", "STL")
    assert_error(
        client.post("/v1/render", content=b"{not json", headers={"content-type": "application/json"}),
        422,
        "body",
        "JSON",
    )
    nan = b'{"mesh": "cube", "scene": {"material": {"ks": NaN}}}'
    r = client.post("/v1/render", content=nan, headers={"content-type": "application/json"})
    assert r.status_code == 422
    assert r.json()["field"].startswith("scene.material.ks") or r.json()["field"] == "body"
    assert_error(
        client.post("/v1/render", json={"mesh": "cube", "scene": {"colour": 1}}),
        422,
        "scene.colour",
        "Extra inputs",
    )
    assert_error(client.get("/v1/render/cube", params={"ks": 2}), 422, "ks", "less than or equal to 1")
    assert_error(client.get("/v1/render/cube", params={"bogus": 1}), 422, "bogus", "")
    assert_error(client.get("/v1/render/cube", params={"ks": "nan"}), 422, "ks", "finite")
    assert_error(
        client.post("/v1/render/sheet", json={"mesh": "cube", "vary": {"field": "material.m", "values": []}}),
        422,
        "vary.values",
        "at least 1",
    )
    assert_error(
        client.post(
            "/v1/render/sheet",
            json={"mesh": "cube", "variations": [{"output": {"width": 32}}, {"output": {"width": 40}}]},
        ),
        422,
        "variations[1].output",
        "same output",
    )
    assert client.get("/v1/nothing-here").json()["status"] == 404


# ------------------------------------------------------------------------------ auth, ops, logs


def test_auth(server):
    with server.client(auth=False) as anonymous:
        assert anonymous.get("/healthz").status_code == 200
        assert anonymous.get("/readyz").json() == {"ready": True}  # status only (test_front_door.py)
        for path in ("/v1/meshes", "/metrics", "/v1/render/cube"):
            r = anonymous.get(path)
            assert_error(r, 401, "authorization", "bearer token")
            assert r.headers["www-authenticate"] == "Bearer"
        wrong = anonymous.get("/v1/meshes", headers={"Authorization": f"Bearer {TOKEN}x"})
        assert wrong.status_code == 401
        assert anonymous.get("/v1/meshes", headers={"Authorization": f"Basic {TOKEN}"}).status_code == 401
        assert anonymous.get("/v1/meshes", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200


def test_ops_endpoints(client):
    assert client.get("/healthz").json()["status"] == "ok"
    ready = client.get("/readyz").json()
    assert ready["ready"] is True
    assert len(ready["workers"]) == 2
    meshes = client.get("/v1/meshes").json()
    assert [m["name"] for m in meshes["builtin"]] == builtin_names()
    spec = client.get("/openapi.json").json()
    for path in ("/v1/render", "/v1/render/{mesh}", "/v1/render/sheet", "/v1/meshes", "/healthz", "/readyz"):
        assert path in spec["paths"]
    assert "Scene" in spec["components"]["schemas"]
    assert "text/html" in client.get("/docs").headers["content-type"]
    metrics = client.get("/metrics").text
    for name in (
        'facet_http_requests_total{method="GET",route="/v1/render/{mesh}",status="200"}',
        'facet_render_seconds_bucket{le="0.5",shading="phong"}',
        "facet_queue_depth",
        "facet_worker_restarts_total",
        "facet_workers_alive 2.0",
    ):
        assert name in metrics


def test_access_log_lines(server, client):
    client.get("/v1/render/cube", params={"width": 16, "height": 16}, headers={"X-Request-ID": "trace-42"})
    for _ in range(50):  # the line is written just after the response is sent
        lines = [json.loads(line) for line in server.log().splitlines() if line.startswith("{")]
        mine = [line for line in lines if line["id"] == "trace-42"]
        if mine:
            break
        time.sleep(0.05)
    assert len(mine) == 1
    assert mine[0]["status"] == 200 and mine[0]["path"] == "/v1/render/cube"
    assert mine[0]["ms"] >= mine[0]["render_ms"] > 0
    assert {line["status"] for line in lines} >= {200, 401, 404, 413, 422}


def test_serve_refuses_public_bind_without_token():
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("example.com")
    assert bind_refusal("0.0.0.0", None, False) is not None
    assert bind_refusal("0.0.0.0", "t", False) is None and bind_refusal("0.0.0.0", None, True) is None
    result = subprocess.run(
        [sys.executable, "-m", "app.cli", "serve", "--host", "0.0.0.0", "--port", "1"],
        env=serve_env(),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    assert "FACET_API_TOKEN" in result.stderr and "--insecure" in result.stderr


def test_bench_http_quick(tmp_path):
    command = [sys.executable, "-m", "app.cli", "bench", "http", "--quick", "--out", str(tmp_path)]
    result = subprocess.run(command, env=serve_env(), cwd=ROOT, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stderr[-2000:]
    lines = result.stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.lstrip().startswith("concurrency"))
    for column in ("requests", "errors", "req/s", "p50 ms", "p99 ms", "in-process ms"):
        assert column in lines[header]
    assert [int(line.split()[0]) for line in lines[header + 2 : header + 5]] == [1, 4, 16]
    assert "in-process render_png: median" in result.stdout
    document = json.loads((tmp_path / "http.json").read_text())
    assert [row["concurrency"] for row in document["rows"]] == [1, 4, 16]
    for row in document["rows"]:
        assert row["errors"] == 0 and row["requests"] == 12
        assert row["p99_ms"] >= row["p50_ms"] > 0 and row["throughput"] > 0
