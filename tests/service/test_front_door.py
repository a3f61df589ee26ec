"""The front door with ``FACET_API_TOKEN`` set, against a real ``facet serve`` (uvicorn on
127.0.0.1): what answers without the token (the playground page and its assets, the API docs and
everything Swagger UI loads, the OpenAPI document, /healthz, the status of /readyz) and what does
not (every render endpoint, /v1/meshes, /metrics, the details of /readyz, any other path)."""

from __future__ import annotations

import re
import socket
from collections.abc import Iterator

import httpx
import pytest
import trimesh

from app.service.middleware import PUBLIC_PATHS, PUBLIC_PREFIXES, is_public
from tests.server import Server

TOKEN = "front-door-token-91c2"
SMALL = {"output": {"width": 32, "height": 24, "samples": 1}}


@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    env = {"FACET_WORKERS": "1", "FACET_API_TOKEN": TOKEN, "FACET_ACCESS_LOG": "false"}
    with Server(env) as running:
        yield running


@pytest.fixture(scope="module")
def anonymous(server: Server) -> Iterator[httpx.Client]:
    with server.client(auth=False) as client:
        yield client


@pytest.fixture(scope="module")
def client(server: Server) -> Iterator[httpx.Client]:
    with server.client() as c:
        yield c


def assert_401(response: httpx.Response) -> None:
    assert response.status_code == 401, (response.request.url, response.status_code, response.text[:200])
    assert response.headers["www-authenticate"] == "Bearer"
    if response.request.method != "HEAD":
        body = response.json()
        assert body["status"] == 401 and body["field"] == "authorization"


def referenced(html: str) -> list[str]:
    """The same-origin URLs a page loads: its scripts, stylesheets and icons."""
    urls = re.findall(r"""(?:src|href)\s*=\s*["'](/[^"'#?]*)""", html)
    return sorted({u for u in urls if not u.startswith("//")})


# ----------------------------------------------------------------------------------- public


PUBLIC = [
    "/",
    "/playground/playground.js",
    "/playground/controls.js",
    "/playground/playground.css",
    "/playground/defaults.json",
    "/docs",
    "/docs/oauth2-redirect",
    "/redoc",
    "/openapi.json",
    "/static-offline-docs/swagger-ui-bundle.js",
    "/static-offline-docs/swagger-ui.css",
    "/static-offline-docs/favicon.png",
    "/healthz",
    "/readyz",
]


@pytest.mark.parametrize("path", PUBLIC)
def test_public_paths_answer_without_the_token(anonymous: httpx.Client, path: str) -> None:
    response = anonymous.get(path)
    assert response.status_code == 200, (path, response.text[:200])
    assert "www-authenticate" not in response.headers


def test_the_allow_list_is_what_the_tests_cover() -> None:
    assert all(is_public(path) for path in PUBLIC)
    assert PUBLIC_PATHS | {p.rstrip("/") for p in PUBLIC_PREFIXES} == {
        "/", "/healthz", "/readyz", "/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc",
        "/playground", "/static-offline-docs",
    }  # fmt: skip


def test_the_playground_and_swagger_ui_load_everything_without_the_token(anonymous: httpx.Client) -> None:
    page = anonymous.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assets = referenced(page.text)
    assert "/playground/playground.js" in assets and "/playground/playground.css" in assets
    docs = anonymous.get("/docs")
    assert docs.status_code == 200 and "text/html" in docs.headers["content-type"]
    swagger = referenced(docs.text)
    assert any(u.endswith("swagger-ui-bundle.js") for u in swagger)
    assert any(u.endswith("swagger-ui.css") for u in swagger)
    assert "'/openapi.json'" in docs.text or '"/openapi.json"' in docs.text  # what Swagger UI fetches
    redoc = referenced(anonymous.get("/redoc").text)
    assert any(u.endswith("redoc.standalone.js") for u in redoc)
    for url in assets + swagger + redoc:
        if url in ("/docs", "/openapi.json"):  # the page's own links, fetched above and below
            continue
        response = anonymous.get(url)
        assert response.status_code == 200, url
        assert len(response.content) > 0, url
    spec = anonymous.get("/openapi.json").json()
    assert spec["components"]["securitySchemes"] == {"bearer": {"type": "http", "scheme": "bearer"}}


def test_healthz_is_status_only(anonymous: httpx.Client) -> None:
    assert anonymous.get("/healthz").json()["status"] == "ok"


def test_readyz_without_the_token_is_status_only(anonymous: httpx.Client, client: httpx.Client) -> None:
    bare = anonymous.get("/readyz")
    assert bare.status_code == 200 and bare.json() == {"ready": True}
    wrong = anonymous.get("/readyz", headers={"Authorization": f"Bearer {TOKEN}x"})
    assert wrong.status_code == 200 and wrong.json() == {"ready": True}  # public: a bad token is no token
    full = client.get("/readyz")
    assert full.status_code == 200
    details = full.json()
    assert details["ready"] is True
    assert {"workers", "queue_depth", "queue_size", "last_probe_age_s", "last_probe_error"} <= set(details)
    assert len(details["workers"]) == 1 and "pid" in details["workers"][0]


# -------------------------------------------------------------------------------- protected


def _requests() -> list[tuple[str, str, dict[str, object]]]:
    stl = trimesh.creation.box().export(file_type="stl")
    sheet = {"mesh": "cube", "scene": SMALL, "vary": {"field": "material.m", "values": [1, 10]}}
    return [
        ("POST", "/v1/render", {"json": {"mesh": "cube", "scene": SMALL}}),
        ("POST", "/v1/render", {"files": {"mesh": ("box.stl", stl)}}),
        ("GET", "/v1/render/cube", {"params": {"width": 32, "height": 24, "samples": 1}}),
        ("HEAD", "/v1/render/cube", {"params": {"width": 32, "height": 24, "samples": 1}}),
        ("POST", "/v1/render/sheet", {"json": sheet}),
        ("GET", "/v1/meshes", {}),
        ("POST", "/v1/meshes", {"files": {"mesh": ("box.stl", stl)}}),
        ("GET", "/metrics", {}),
    ]


PROTECTED = _requests()
IDS = [f"{method} {path} {'+'.join(kw) or '-'}" for method, path, kw in PROTECTED]


@pytest.mark.parametrize(("method", "path", "kwargs"), PROTECTED, ids=IDS)
def test_protected_endpoints_need_the_token(
    anonymous: httpx.Client, client: httpx.Client, method: str, path: str, kwargs: dict
) -> None:
    assert_401(anonymous.request(method, path, **kwargs))
    for wrong in (f"Bearer {TOKEN}x", f"Basic {TOKEN}", TOKEN, "Bearer", f"Bearer {TOKEN[:-1]}"):
        assert_401(anonymous.request(method, path, headers={"Authorization": wrong}, **kwargs))
    response = client.request(method, path, **kwargs)
    assert response.status_code != 401
    assert response.status_code in (200, 201), (method, path, response.status_code, response.text[:300])
    assert_401(anonymous.request(method, path, **kwargs))  # still: a valid request before changes nothing


@pytest.mark.parametrize("path", ["/v1/nothing-here", "/favicon.ico", "/healthz/", "/docs/x", "/redoc/x"])
def test_every_other_path_needs_the_token(anonymous: httpx.Client, client: httpx.Client, path: str) -> None:
    assert_401(anonymous.get(path))
    assert client.get(path).status_code in (404, 307)  # 307: /healthz/ -> /healthz


def _raw_get(server: Server, target: str) -> tuple[int, bytes]:
    """A request line as given (httpx would normalise the dot segments away)."""
    with socket.create_connection(("127.0.0.1", server.port), timeout=30) as sock:
        sock.sendall(f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n".encode())
        data = b""
        while chunk := sock.recv(65536):
            data += chunk
    status = int(data.split(b" ", 2)[1])
    return status, data.partition(b"\r\n\r\n")[2]


@pytest.mark.parametrize(
    "target",
    [
        "/playground/../v1/meshes",
        "/playground/%2e%2e/v1/meshes",
        "/playground/..%2fv1/meshes",
        "/static-offline-docs/../metrics",
        "/healthz/../metrics",
        "/docs/../v1/meshes",
        "//v1/meshes",
    ],
)
def test_a_public_prefix_opens_no_protected_route(server: Server, target: str) -> None:
    status, body = _raw_get(server, target)
    assert status in (401, 404), (target, status, body[:200])
    assert b"builtin" not in body and b"facet_http" not in body


def test_serve_runs_the_guarded_protocol(server: Server) -> None:
    assert "lacks internals" not in server.log()  # http_guard.http_protocol found all it relies on
