"""The details of bearer auth (issue 19), against a real ``facet serve`` with a token: two
``Authorization`` headers are a 400; a token with surrounding whitespace stops ``facet serve`` at
start-up; renders are private to the credential; uploads are not listed; and the public paths that
SECURITY.md and docs/docker.md name are exactly the code's allow-list."""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Iterator

import httpx
import pytest
import trimesh
from pydantic import ValidationError

from app.service.middleware import PUBLIC_PATHS, PUBLIC_PREFIXES
from app.settings.service import Settings
from tests.server import ROOT, Server, free_port, serve_env

TOKEN = "auth-details-token-7f3a"
SMALL = {"width": "32", "height": "24", "samples": "1"}


@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    with Server({"FACET_WORKERS": "1", "FACET_API_TOKEN": TOKEN, "FACET_ACCESS_LOG": "false"}) as running:
        yield running


@pytest.mark.parametrize("second", [TOKEN, "not-the-token"])
def test_two_authorization_headers_are_a_400(server: Server, second: str) -> None:
    headers = httpx.Headers([("Authorization", f"Bearer {TOKEN}"), ("Authorization", f"Bearer {second}")])
    with httpx.Client(base_url=server.url, timeout=60) as client:
        response = client.get("/v1/meshes", headers=headers)
        assert client.get("/v1/meshes", headers={"Authorization": f"Bearer {TOKEN}"}).status_code == 200
    assert response.status_code == 400
    body = response.json()
    assert body["field"] == "authorization" and "more than once" in body["message"]


@pytest.mark.parametrize("padded", [" abc ", "abc\n", "\tabc"])
def test_a_padded_token_is_refused_at_start_up(padded: str) -> None:
    env = serve_env({"FACET_API_TOKEN": padded, "FACET_WORKERS": "1"})
    command = [sys.executable, "-m", "app.cli", "serve", "--port", str(free_port())]
    done = subprocess.run(command, env=env, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "FACET_API_TOKEN" in done.stderr and "whitespace" in done.stderr
    assert padded not in done.stderr  # the token itself is not printed
    with pytest.raises(ValidationError, match="whitespace"):
        Settings(api_token=padded)


def test_renders_are_private_to_the_token(server: Server) -> None:
    with server.client() as client:
        first = client.get("/v1/render/cube", params=SMALL)
        again = client.get("/v1/render/cube", params=SMALL, headers={"If-None-Match": first.headers["etag"]})
    assert (first.status_code, again.status_code) == (200, 304)
    for response in (first, again):
        assert response.headers["cache-control"].startswith("private, max-age=")
        assert "public" not in response.headers["cache-control"]
        assert "Authorization" in response.headers.get_list("vary")


def test_uploads_are_not_listed_with_a_token(server: Server) -> None:
    stl = trimesh.creation.box().export(file_type="stl")
    with server.client() as client:
        uploaded = client.post("/v1/meshes", files={"mesh": ("box.stl", stl)})
        listing = client.get("/v1/meshes").json()
        one = client.get(f"/v1/meshes/{uploaded.json()['hash']}")
    assert uploaded.status_code == 201
    assert listing["uploaded"] == [] and listing["builtin"]
    assert one.status_code == 200 and one.json()["triangles"] == 12  # reached by its hash


@pytest.mark.parametrize(
    ("token", "setting", "listed"),
    [(None, None, True), ("t", None, False), ("t", "true", True), (None, "false", False), ("t", "", False)],
)
def test_the_listing_setting(token: str | None, setting: str | None, listed: bool) -> None:
    assert Settings(api_token=token, list_uploads=setting).uploads_listed() is listed


# ------------------------------------------------------------------- the documented allow-list

DOCUMENTED = re.compile(r"<!-- public-paths:.*?-->(.*?)<!-- /public-paths -->", re.S)


@pytest.mark.parametrize("page", ["SECURITY.md", "docs/docker.md"])
def test_the_documented_public_paths_are_the_code_s(page: str) -> None:
    sections = DOCUMENTED.findall((ROOT / page).read_text())
    assert len(sections) == 1, f"{page}: one public-paths section expected"
    documented = set(re.findall(r"`(/[^`\s]*)`", sections[0]))
    assert documented == PUBLIC_PATHS | set(PUBLIC_PREFIXES)
