"""The playground page end to end: Debian's headless Chromium, driven by Playwright (no downloaded
browser), against a real ``facet serve`` on 127.0.0.1 on a free port (api.create_app mounts the page at /).

The page tells the test where it is through attributes on <html>: ``data-request-seq`` (the newest
render request), ``data-render-seq`` (the request whose answer is shown), ``data-render-state``
(busy / ok / error) and ``data-pending`` (a debounced change not yet sent).

The last test saves a screenshot to tests/_failures/playground.png; with FACET_UPDATE_SCREENSHOT=1
(or when it is missing) also to docs/img/playground.png, the committed picture of the docs.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.server import ROOT, Server

sync_api = pytest.importorskip("playwright.sync_api", reason="pip install -e '.[dev]' (playwright)")

CHROMIUM = Path("/usr/bin/chromium")
APT_LINE = "apt-get update && apt-get install -y --no-install-recommends chromium"
FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
SCREENSHOT = ROOT / "tests" / "_failures" / "playground.png"
DOCS_SCREENSHOT = ROOT / "docs" / "img" / "playground.png"
TIMEOUT_MS = 30_000


def _ensure_chromium() -> None:
    if CHROMIUM.exists():
        return
    if os.geteuid() != 0:
        pytest.skip(f"Chromium is missing; run as root: {APT_LINE}")
    subprocess.run(["bash", str(ROOT / "scripts" / "system-deps"), "chromium"], check=True, timeout=900)


@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    with Server({"FACET_WORKERS": "1", "FACET_ACCESS_LOG": "false"}) as srv:  # facet serve
        yield srv


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    _ensure_chromium()
    with sync_api.sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=FLAGS)
        yield chromium
        chromium.close()


class Console(list[str]):
    """Console errors and uncaught exceptions of a page; ``allow`` holds expected substrings."""

    def __init__(self) -> None:
        super().__init__()
        self.allow: list[str] = []

    def unexpected(self) -> list[str]:
        return [m for m in self if not any(a in m for a in self.allow)]


def _page(browser: Any, server: Server) -> Iterator[Any]:
    context = browser.new_context(
        viewport={"width": 1400, "height": 900},
        permissions=["clipboard-read", "clipboard-write"],
        base_url=server.url,
    )
    pg = context.new_page()
    pg.set_default_timeout(TIMEOUT_MS)
    console = Console()
    pg.on("console", lambda m: console.append(f"console: {m.text}") if m.type == "error" else None)
    pg.on("pageerror", lambda e: console.append(f"pageerror: {e}"))
    pg.console = console
    yield pg
    context.close()
    assert console.unexpected() == []


@pytest.fixture
def page(browser: Any, server: Server) -> Iterator[Any]:
    yield from _page(browser, server)


TOKEN = "playground-token-5d1e"


@pytest.fixture(scope="module")
def token_server() -> Iterator[Server]:
    env = {"FACET_WORKERS": "1", "FACET_ACCESS_LOG": "false", "FACET_API_TOKEN": TOKEN}
    with Server(env) as srv:
        yield srv


@pytest.fixture
def token_page(browser: Any, token_server: Server) -> Iterator[Any]:
    yield from _page(browser, token_server)


def _seq(page: Any) -> int:
    return int(page.evaluate("Number(document.documentElement.dataset.requestSeq || 0)"))


def settle(page: Any, after: int) -> str:
    """Wait until a render requested after request ``after`` is shown; returns the render state."""
    page.wait_for_function(
        """(n) => {
            const d = document.documentElement.dataset;
            return d.pending === undefined && d.renderState !== "busy"
                && Number(d.renderSeq) === Number(d.requestSeq) && Number(d.renderSeq) > n;
        }""",
        arg=after,
    )
    return str(page.evaluate("document.documentElement.dataset.renderState"))


def change(page: Any, action: Any) -> str:
    before = _seq(page)
    action()
    return settle(page, before)


def open_page(page: Any, fragment: str = "") -> None:
    page.goto("/" + fragment)
    assert settle(page, 0) == "ok"


def shown_png(page: Any, index: int = 0) -> bytes:
    """The bytes of the PNG the page shows (its blob: URL), as the browser received them."""
    b64 = page.evaluate(
        """async (i) => {
            const img = document.querySelectorAll("#views img")[i];
            const bytes = new Uint8Array(await (await fetch(img.src)).arrayBuffer());
            let s = "";
            for (let j = 0; j < bytes.length; j += 0x8000) {
                s += String.fromCharCode(...bytes.subarray(j, j + 0x8000));
            }
            return btoa(s);
        }""",
        index,
    )
    return base64.b64decode(b64)


def png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def copied(page: Any, button: str) -> str:
    page.click(button)
    page.wait_for_function("document.documentElement.dataset.copied !== undefined")
    return str(page.evaluate("navigator.clipboard.readText()"))


def run_curl(command: str, cwd: Path) -> bytes:
    if shutil.which("curl") is None:
        pytest.skip("curl is missing; run as root: apt-get install -y curl")
    done = subprocess.run(["bash", "-c", command], cwd=cwd, capture_output=True, timeout=60)
    assert done.returncode == 0, done.stderr.decode(errors="replace")
    return (cwd / "facet.png").read_bytes()


def m_box(page: Any) -> Any:
    return page.locator('input[type="number"][data-path="material.m"]')


# ---------------------------------------------------------------------------------------- tests


def test_page_loads_renders_and_links_the_docs(page: Any, server: Server) -> None:
    open_page(page)
    assert page.console == []
    data = shown_png(page)
    assert png_size(data) == (480, 480)
    assert page.locator("#mesh-select").input_value() == "builtin:teapot"
    status = page.inner_text("#status")
    assert " ms" in status and "phong" in status
    assert page.get_attribute("#docs-link", "href") == "/docs"
    with server.client() as client:
        assert client.get("/docs").status_code == 200
        assert client.get("/playground/playground.css").headers["content-type"].startswith("text/css")


def test_changing_m_changes_the_image_and_the_newest_value_wins(page: Any, server: Server) -> None:
    open_page(page)
    first = shown_png(page)
    assert change(page, lambda: m_box(page).fill("200")) == "ok"
    second = shown_png(page)
    assert second != first
    slider = float(page.locator('input[type="range"][data-path="material.m"]').input_value())
    assert slider == pytest.approx(0.5754, abs=2e-3)  # log1p(200) / log1p(1e4)

    def burst() -> None:  # faster than the debounce: older requests are dropped or ignored
        for value in ("1", "3", "7", "50", "3"):
            m_box(page).fill(value)

    assert change(page, burst) == "ok"
    scene = {"material": {"m": 3}, "output": {"width": 480, "height": 480}}
    with server.client() as client:
        reply = client.post("/v1/render", json={"mesh": "teapot", "scene": scene})
    assert reply.status_code == 200
    assert shown_png(page) == reply.content


def test_lights_add_edit_remove(page: Any) -> None:
    open_page(page)
    one = shown_png(page)
    assert change(page, lambda: page.click("#add-light")) == "ok"
    assert page.locator("#lights .light").count() == 2
    two = shown_png(page)
    assert two != one
    second = page.locator("#lights .light").nth(1)
    assert change(page, lambda: second.locator("select").select_option("point")) == "ok"
    assert page.locator("#lights .light").nth(1).locator('[data-path="lights[1].attenuation"]').count() > 0
    assert shown_png(page) != two
    remove = page.locator("#lights .light").nth(1).locator("button.remove")
    assert change(page, lambda: remove.click()) == "ok"
    assert shown_png(page) == one  # back to the same scene: the same bytes


def test_invalid_values_show_an_error_next_to_the_field(page: Any) -> None:
    page.console.allow.append("status of 422")
    open_page(page)
    good = shown_png(page)
    assert change(page, lambda: m_box(page).fill("2e9")) == "error"
    error = page.locator('.field[data-path="material.m"] > .err')
    assert "less than or equal to 1000000000" in error.inner_text()
    assert error.is_visible()
    assert page.locator(".field.invalid").count() == 1
    assert shown_png(page) == good  # the last good image stays (dimmed)

    assert change(page, lambda: m_box(page).fill("11")) == "ok"
    assert error.inner_text() == ""
    assert page.locator(".invalid").count() == 0

    light = page.locator("#lights .light").first
    assert change(page, lambda: light.locator("select").select_option("point")) == "ok"
    attenuation = light.locator('[data-path="lights[0].attenuation"] input')
    assert change(page, lambda: attenuation.nth(0).fill("0")) == "error"
    assert "must not all be zero" in light.locator(":scope > .err").inner_text()
    assert change(page, lambda: attenuation.nth(0).fill("1")) == "ok"

    assert change(page, lambda: page.locator('input[data-path="output.width"]').fill("0")) == "error"
    width_error = page.locator('.field[data-path="output.width"] > .err').inner_text()
    assert "greater than or equal to 1" in width_error


def test_copy_as_curl_and_json_reproduce_the_shown_png(page: Any, server: Server, tmp_path: Path) -> None:
    open_page(page)
    change(page, lambda: m_box(page).fill("42.5"))
    change(page, lambda: page.click("#add-light"))
    change(page, lambda: page.locator('select[data-path="shading"]').select_option("gouraud"))
    shown = shown_png(page)

    command = copied(page, "#copy-curl")
    assert "--data-binary" in command and f"{server.url}/v1/render" in command
    assert run_curl(command, tmp_path) == shown

    scene = json.loads(copied(page, "#copy-json"))
    assert scene["material"] == {"m": 42.5} and scene["shading"] == "gouraud" and len(scene["lights"]) == 2
    with server.client() as client:
        reply = client.post("/v1/render", json={"mesh": "teapot", "scene": scene})
    assert reply.content == shown


def test_uploading_an_stl_renders_it_and_curl_sends_the_file(page: Any, tmp_path: Path) -> None:
    import trimesh

    stl = tmp_path / "torus.stl"
    torus_mesh = trimesh.creation.torus(major_radius=1.0, minor_radius=0.35)
    stl.write_bytes(torus_mesh.export(file_type="stl"))
    open_page(page)
    teapot = shown_png(page)
    assert change(page, lambda: page.set_input_files("#mesh-file", str(stl))) == "ok"
    assert page.inner_text("#mesh-info").startswith(f"torus: {len(torus_mesh.faces):,} triangles")
    assert page.locator("#mesh-select").input_value().startswith("upload:")
    torus = shown_png(page)
    assert torus != teapot and png_size(torus) == (480, 480)

    change(page, lambda: m_box(page).fill("5"))
    command = copied(page, "#copy-curl")
    assert "-F 'mesh=@torus.stl'" in command and "--form-string" in command
    assert run_curl(command, tmp_path) == shown_png(page)


def test_compare_shows_flat_gouraud_and_phong(page: Any) -> None:
    open_page(page)
    change(page, lambda: page.locator("#mesh-select").select_option("builtin:icosphere1"))
    assert change(page, lambda: page.check("#compare")) == "ok"
    images = page.locator("#views img")
    assert [images.nth(i).get_attribute("data-shading") for i in range(3)] == ["flat", "gouraud", "phong"]
    tiles = {shown_png(page, i) for i in range(3)}
    assert len(tiles) == 3
    assert page.inner_text("#status").count(" / ") == 2


def test_drag_orbits_and_wheel_zooms(page: Any) -> None:
    open_page(page)
    before = shown_png(page)
    box = page.locator("#views").bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2

    def drag() -> None:
        page.mouse.move(x, y)
        page.mouse.down()
        page.mouse.move(x + 60, y + 20, steps=4)
        page.mouse.up()

    assert change(page, drag) == "ok"
    azimuth = float(page.locator('input[type="number"][data-path="camera.azimuth"]').input_value())
    elevation = float(page.locator('input[type="number"][data-path="camera.elevation"]').input_value())
    assert azimuth == pytest.approx(0.0, abs=1e-6)  # 30 - 60 * 0.5
    assert elevation == pytest.approx(30.0, abs=1e-6)  # 20 + 20 * 0.5
    assert shown_png(page) != before

    def wheel() -> None:
        page.mouse.move(x, y)
        page.mouse.wheel(0, -200)

    assert change(page, wheel) == "ok"
    zoom = float(page.locator('input[type="number"][data-path="camera.zoom"]').input_value())
    assert zoom == pytest.approx(1.35, abs=0.01)  # exp(200 * 0.0015)


def test_with_a_token_the_page_asks_for_it_then_renders(token_page: Any) -> None:
    """FACET_API_TOKEN set: the page, its assets and the defaults load without it; the mesh list and
    the renders need it. The page asks for the token, sends it as a bearer token, keeps it for the tab."""
    page = token_page
    page.console.allow.append("status of 401")  # the mesh list, refused before the token is given
    requests: list[Any] = []
    page.on("request", requests.append)
    page.goto("/")
    page.wait_for_function("document.documentElement.dataset.renderState === 'error'")
    assert page.inner_text("#status") == "API token required"
    field = page.locator('.field[data-path="authorization"]')
    assert "bearer token" in field.locator(":scope > .err").inner_text()
    assert page.locator("#api-token").is_visible()  # the Connection section was opened
    assert page.evaluate("document.activeElement.id") == "api-token"
    assert page.locator("#views img").count() == 0

    page.locator("#api-token").fill("wrong-token")
    with page.expect_response(lambda r: r.url.endswith("/v1/meshes")) as refused:
        page.locator("#api-token").press("Enter")
    assert refused.value.status == 401
    assert refused.value.request.all_headers().get("authorization") == "Bearer wrong-token"
    assert page.inner_text("#status") == "API token required"

    page.locator("#api-token").fill(TOKEN)
    page.locator("#api-token").press("Enter")
    assert settle(page, 0) == "ok"
    assert png_size(shown_png(page)) == (480, 480)
    assert field.locator(":scope > .err").inner_text() == ""
    assert page.locator("#mesh-select").input_value() == "builtin:teapot"
    assert page.evaluate("sessionStorage.getItem('facet-token')") == TOKEN
    render = [r for r in requests if r.url.endswith("/v1/render") and r.method == "POST"]
    assert render and render[-1].all_headers().get("authorization") == f"Bearer {TOKEN}"
    assert "Authorization: Bearer $FACET_API_TOKEN" in page.inner_text("#request-text")

    assert change(page, lambda: m_box(page).fill("80")) == "ok"  # and it keeps rendering

    page.reload()  # the token is kept for the tab: the page renders at once
    assert settle(page, 0) == "ok"
    assert page.locator("#api-token").input_value() == TOKEN


def test_with_a_token_swagger_ui_loads_without_it(token_page: Any) -> None:
    page = token_page
    page.goto("/docs")
    page.wait_for_selector(".swagger-ui .info .title")  # its assets and /openapi.json all loaded
    assert "Facet" in page.inner_text(".swagger-ui .info .title")
    assert page.locator(".swagger-ui .btn.authorize").count() == 1  # the bearer scheme is declared


def test_screenshot(page: Any) -> None:
    """The picture for the docs: a link with a state in its fragment restores that state."""
    state = {
        "mesh": "teapot",
        "scene": {
            "material": {"m": 30, "diffuse_color": [0.85, 0.45, 0.2]},
            "lights": [
                {"type": "directional", "direction": [-0.4, 0.6, 0.7], "color": [1, 1, 1]},
                {"type": "directional", "direction": [0.7, 0.3, 0.6], "color": [0.35, 0.55, 1.0]},
            ],
            "output": {"width": 480, "height": 480},
        },
    }
    open_page(page, "#" + json.dumps(state))
    page.reload()  # the second time on a warm worker: the render time shown is a typical one
    assert settle(page, 0) == "ok"
    assert page.locator("#lights .light").count() == 2
    assert page.locator('input[type="number"][data-path="material.m"]').input_value() == "30"
    SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOT))
    if os.environ.get("FACET_UPDATE_SCREENSHOT") == "1" or not DOCS_SCREENSHOT.exists():
        shutil.copyfile(SCREENSHOT, DOCS_SCREENSHOT)
