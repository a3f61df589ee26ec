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

from app.mesh import content_digest
from tests.server import ROOT, Server
from tests.service.test_upload_siblings import quad_gltf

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


def watch_renders(page: Any) -> list[dict[str, Any]]:
    """The scenes of the page's POST /v1/render requests, in order (register before page.goto)."""
    scenes: list[dict[str, Any]] = []

    def seen(request: Any) -> None:
        if request.method == "POST" and request.url.endswith("/v1/render"):
            scenes.append(json.loads(request.post_data)["scene"])

    page.on("request", seen)
    return scenes


def pixels(png: bytes) -> Any:
    """The PNG's RGB pixels, (N, 3) int, without the black background."""
    import io

    import numpy as np
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3).astype(int)
    return rgb[rgb.max(axis=1) > 8]


def count_hue(rgb: Any, channel: int) -> int:
    """Pixels where ``channel`` is lit and clearly dominates the other two (a red, green or blue)."""
    others = [c for c in range(3) if c != channel]
    return int(((rgb[:, channel] > 60) & (rgb[:, others].max(axis=1) < rgb[:, channel] * 0.3)).sum())


# two quads side by side (z = 0, facing +z), one material each: red on the left, blue on the right
QUADS_OBJ = (
    "mtllib parts.mtl\nv -1 -1 0\nv 0 -1 0\nv -1 1 0\nv 0 1 0\nv 1 -1 0\nv 1 1 0\n"
    "usemtl red\nf 1 2 3\nf 2 4 3\nusemtl blue\nf 2 5 4\nf 5 6 4\n"
)
QUADS_MTL = "newmtl red\nKa 1 0 0\nKd 1 0 0\nKs 0 0 0\nnewmtl blue\nKa 0 0 1\nKd 0 0 1\nKs 0 0 0\n"


def write_quads(folder: Path) -> tuple[Path, Path]:
    obj, mtl = folder / "quads.obj", folder / "parts.mtl"
    obj.write_text(QUADS_OBJ)
    mtl.write_text(QUADS_MTL)
    return obj, mtl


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


def test_the_studio_preset_by_default_and_the_lecture_without_it(page: Any) -> None:
    """The page starts with the studio preset (issue 14 item 7): the first render request names it
    and leaves the lights to it; "Lecture" sends no preset (one light, tone clamp, linear output)."""
    scenes = watch_renders(page)
    open_page(page)
    assert scenes[0]["preset"] == "studio"
    assert "lights" not in scenes[0] and "camera" not in scenes[0]  # the preset fills them
    assert page.locator("#preset").input_value() == "studio"
    assert page.locator('select[data-path="output.tone"]').input_value() == "fit"
    assert page.locator('input[type="checkbox"][data-path="output.srgb"]').is_checked()
    studio = shown_png(page)

    assert change(page, lambda: page.locator("#preset").select_option("lecture")) == "ok"
    assert "preset" not in scenes[-1] and "lights" not in scenes[-1]
    assert page.locator("#lights .light").count() == 1
    assert page.locator('select[data-path="output.tone"]').input_value() == "clamp"
    assert page.locator('input[type="number"][data-path="camera.azimuth"]').input_value() == "30"
    lecture = shown_png(page)
    assert lecture != studio
    assert "preset" not in json.loads(copied(page, "#copy-json"))

    assert change(page, lambda: m_box(page).fill("30")) == "ok"  # kept across a switch of the look
    assert change(page, lambda: page.locator("#preset").select_option("studio")) == "ok"
    assert scenes[-1] == {"preset": "studio", "material": {"m": 30}, "output": {"width": 480, "height": 480}}
    assert page.locator("#lights .light").count() == 3

    # an edited rig replaces the preset's lights: the control says so, and offers them back
    ambient = page.locator('input[type="number"][data-path="ambient"]')
    assert change(page, lambda: ambient.fill("0.5")) == "ok"
    assert page.locator("#preset").input_value() == "custom"
    assert scenes[-1]["preset"] == "studio" and scenes[-1]["ambient"] == [0.5, 0.5, 0.5]
    assert change(page, lambda: page.click("#preset-restore")) == "ok"
    assert page.locator("#preset").input_value() == "studio" and "ambient" not in scenes[-1]


def test_crease_angle_number_or_none(page: Any) -> None:
    scenes = watch_renders(page)
    open_page(page)
    box = page.locator('input[type="number"][data-path="normals.crease_angle"]')
    none = page.locator('input[type="checkbox"][data-path="normals.crease_angle"]')
    assert box.input_value() == "43" and not none.is_checked()  # defaults.json's crease_angle
    assert change(page, lambda: none.check()) == "ok"
    assert scenes[-1]["normals"] == {"crease_angle": None} and box.is_disabled()
    plain = shown_png(page)
    assert change(page, lambda: none.uncheck()) == "ok"
    assert "normals" not in scenes[-1] and box.input_value() == "43"
    assert change(page, lambda: box.fill("20")) == "ok"
    assert scenes[-1]["normals"] == {"crease_angle": 20}
    assert shown_png(page) != plain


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
    scene = {"preset": "studio", "material": {"m": 3}, "output": {"width": 480, "height": 480}}
    with server.client() as client:
        reply = client.post("/v1/render", json={"mesh": "teapot", "scene": scene})
    assert reply.status_code == 200
    assert shown_png(page) == reply.content


def test_lights_add_edit_remove(page: Any) -> None:
    """The light editor shows the studio preset's rig; edited lights replace it (the preset control
    says so) and back to the rig's own lights the request and the image are the preset's again."""
    open_page(page)
    one = shown_png(page)
    rig = page.locator("#lights .light").count()
    assert rig == 3  # key, fill and rim
    assert page.locator("#preset").input_value() == "studio"
    assert page.locator("#preset-custom").is_hidden()
    assert change(page, lambda: page.click("#add-light")) == "ok"
    assert page.locator("#lights .light").count() == rig + 1
    assert page.locator("#preset").input_value() == "custom"
    assert page.locator("#preset-custom").is_visible()
    two = shown_png(page)
    assert two != one
    added = page.locator("#lights .light").nth(rig)
    assert change(page, lambda: added.locator("select").select_option("point")) == "ok"
    light = page.locator("#lights .light").nth(rig)
    assert light.locator(f'[data-path="lights[{rig}].attenuation"]').count() > 0
    assert shown_png(page) != two
    remove = page.locator("#lights .light").nth(rig).locator("button.remove")
    assert change(page, lambda: remove.click()) == "ok"
    assert shown_png(page) == one  # back to the same scene: the same bytes
    assert page.locator("#preset").input_value() == "studio"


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
    assert scene["material"] == {"m": 42.5} and scene["shading"] == "gouraud"
    assert scene["preset"] == "studio" and len(scene["lights"]) == 4  # the rig's three, and one more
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


def test_uploading_an_obj_with_its_mtl_shows_its_parts_and_colours(page: Any, tmp_path: Path) -> None:
    """OBJ + MTL chosen together: sent as the parts ``mesh`` and ``parts.mtl``; the page lists the
    parts (GET /v1/meshes/{hash}) and the image has both colours; the material source toggle and a
    part's own colour override work; copy as curl sends both files."""
    obj, mtl = write_quads(tmp_path)
    scenes = watch_renders(page)
    open_page(page)
    assert page.locator("#mesh-parts").is_hidden()  # a built-in has no parts
    assert change(page, lambda: page.set_input_files("#mesh-file", [str(obj), str(mtl)])) == "ok"
    # the mesh and its MTL went as the parts "mesh" and "parts.mtl": the service hashed them together
    digest = content_digest(obj.read_bytes(), {"parts.mtl": mtl.read_bytes()})
    assert page.locator("#mesh-select").input_value() == f"upload:{digest}"
    assert page.inner_text("#mesh-info").startswith("quads: 4 triangles")
    assert "with parts.mtl" in page.inner_text("#mesh-info")

    parts = page.locator("#parts-list .part")
    shown = {
        parts.nth(i).get_attribute("data-part"): (
            parts.nth(i).locator(".part-count").inner_text(),
            parts.nth(i).locator(".swatch").input_value(),
        )
        for i in range(parts.count())
    }
    assert shown == {"red": ("2 triangles", "#ff0000"), "blue": ("2 triangles", "#0000ff")}
    red = page.locator('#parts-list .part[data-part="red"]')
    assert page.locator("#mesh-notes").is_hidden()
    assert scenes[-1]["preset"] == "studio"
    assert "+parts" in page.inner_text("#render-variant")
    rgb = pixels(shown_png(page))
    assert count_hue(rgb, 0) > 500 and count_hue(rgb, 2) > 500  # red and blue, both drawn

    command = copied(page, "#copy-curl")
    assert "-F 'mesh=@quads.obj'" in command and "-F 'parts.mtl=@parts.mtl'" in command
    assert run_curl(command, tmp_path) == shown_png(page)

    source = page.locator('select[data-path="material.source"]')
    assert source.is_visible() and source.input_value() == "file"
    assert change(page, lambda: source.select_option("scene")) == "ok"
    assert scenes[-1]["material"] == {"source": "scene"}
    assert "+parts" not in page.inner_text("#render-variant")
    grey = pixels(shown_png(page))
    assert len(grey) > 1000 and int(abs(grey[:, 0] - grey[:, 2]).max()) <= 2  # no file colours: grey
    assert change(page, lambda: source.select_option("file")) == "ok"

    swatch = red.locator(".swatch")  # overridden to green for this part
    assert change(page, lambda: swatch.fill("#00ff00")) == "ok"
    assert scenes[-1]["parts"] == {"red": {"kd": 1, "diffuse_color": [0, 1, 0]}}  # the MTL rule
    rgb = pixels(shown_png(page))
    assert count_hue(rgb, 1) > 500 and count_hue(rgb, 2) > 500 and count_hue(rgb, 0) == 0
    assert change(page, lambda: red.locator(".part-reset").click()) == "ok"
    assert "parts" not in scenes[-1] and swatch.input_value() == "#ff0000"


def test_an_obj_without_its_mtl_shows_the_note(page: Any, tmp_path: Path) -> None:
    obj, _ = write_quads(tmp_path)
    open_page(page)
    assert change(page, lambda: page.set_input_files("#mesh-file", str(obj))) == "ok"
    notes = page.locator("#mesh-notes")
    assert notes.is_visible() and "parts.mtl" in notes.inner_text()
    assert page.locator("#mesh-parts").is_hidden()  # without its MTL the OBJ has no materials


def test_dropping_a_gltf_and_its_buffer(page: Any) -> None:
    """Files dropped on the page upload like the file input's; the .bin goes as the part the
    .gltf's buffer URI names."""
    text, data = quad_gltf("bin/quad%20data.bin")
    files = [("quad.gltf", base64.b64encode(text).decode()),
             ("quad data.bin", base64.b64encode(data).decode())]
    open_page(page)

    def drop() -> None:
        page.evaluate(
            """(files) => {
                const dt = new DataTransfer();
                for (const [name, b64] of files) {
                    const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
                    dt.items.add(new File([bytes], name));
                }
                const at = document.querySelector("#views");
                for (const type of ["dragenter", "dragover", "drop"]) {
                    const init = { dataTransfer: dt, bubbles: true, cancelable: true };
                    at.dispatchEvent(new DragEvent(type, init));
                }
            }""",
            files,
        )

    assert change(page, drop) == "ok"
    # the buffer is keyed by the URI the .gltf writes, as from a folder or a zip (one hash for all)
    digest = content_digest(text, {"bin/quad%20data.bin": data})
    assert page.locator("#mesh-select").input_value() == f"upload:{digest}"  # the part the URI names
    assert page.locator("#drop-hint").is_hidden()
    parts = page.locator("#parts-list .part")
    assert sorted(parts.nth(i).get_attribute("data-part") for i in range(parts.count())) == ["green", "red"]
    rgb = pixels(shown_png(page))
    assert count_hue(rgb, 0) > 500 and count_hue(rgb, 1) > 500
    assert "-F 'bin/quad data.bin=@quad data.bin'" in copied(page, "#copy-curl")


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
    azimuth_box = page.locator('input[type="number"][data-path="camera.azimuth"]')
    elevation_box = page.locator('input[type="number"][data-path="camera.elevation"]')
    az0, el0 = float(azimuth_box.input_value()), float(elevation_box.input_value())
    assert (az0, el0) == pytest.approx((45.0, 35.26439), abs=1e-4)  # the studio preset's iso view
    box = page.locator("#views").bounding_box()
    x, y = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2

    def drag() -> None:
        page.mouse.move(x, y)
        page.mouse.down()
        page.mouse.move(x + 60, y + 20, steps=4)
        page.mouse.up()

    assert change(page, drag) == "ok"
    azimuth = float(azimuth_box.input_value())
    elevation = float(elevation_box.input_value())
    assert azimuth == pytest.approx(az0 - 30.0, abs=1e-6)  # 60 px * 0.5
    assert elevation == pytest.approx(round(el0 + 10.0, 1), abs=1e-6)  # 20 px * 0.5, to 0.1 degree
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


def test_a_link_restores_its_state(page: Any) -> None:
    """A link with a state in its fragment restores that state; a scene without a preset (as every
    link made before presets) is the lecture's look."""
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
    scenes = watch_renders(page)
    open_page(page, "#" + json.dumps(state))
    assert page.locator("#lights .light").count() == 2
    assert page.locator('input[type="number"][data-path="material.m"]').input_value() == "30"
    assert page.locator("#preset").input_value() == "lecture"
    assert scenes[-1] == state["scene"]
    studio = {"mesh": "teapot", "scene": {"preset": "studio", "material": {"m": 30}}}
    page.goto("/#" + json.dumps(studio))  # a new fragment only: the page is still the old one
    page.reload()
    assert settle(page, 0) == "ok"
    assert page.locator("#preset").input_value() == "studio" and page.locator("#lights .light").count() == 3
    assert scenes[-1] == studio["scene"]


def write_toy(folder: Path) -> tuple[Path, Path]:
    """A small multi-material OBJ + MTL for the docs' picture: a plinth, a column, a ball and a cone."""
    import trimesh

    pieces = [
        ("slate", trimesh.creation.box(extents=(2.4, 0.3, 1.6))),
        ("brick", trimesh.creation.cylinder(radius=0.3, height=1.0, sections=48)
            .apply_transform(trimesh.transformations.rotation_matrix(-1.5708, (1, 0, 0)))
            .apply_translation((-0.6, 0.65, -0.2))),
        ("gold", trimesh.creation.icosphere(subdivisions=3, radius=0.42)
            .apply_translation((0.45, 0.57, 0.2))),
        ("leaf", trimesh.creation.cone(radius=0.3, height=0.8, sections=48)
            .apply_transform(trimesh.transformations.rotation_matrix(-1.5708, (1, 0, 0)))
            .apply_translation((0.55, 0.15, -0.5))),
    ]
    lines, offset = ["mtllib toy.mtl"], 1
    for name, mesh in pieces:
        lines += [f"v {x:.5f} {y:.5f} {z:.5f}" for x, y, z in mesh.vertices]
        lines.append(f"usemtl {name}")
        lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in mesh.faces]
        offset += len(mesh.vertices)
    obj, mtl = folder / "toy.obj", folder / "toy.mtl"
    obj.write_text("\n".join(lines) + "\n")
    colours = {"slate": "0.18 0.22 0.30", "brick": "0.70 0.12 0.08", "gold": "0.85 0.62 0.12",
               "leaf": "0.12 0.50 0.20"}
    mtl.write_text("".join(f"newmtl {n}\nKa {c}\nKd {c}\nKs 0.4 0.4 0.4\nNs 40\nillum 2\n"
                           for n, c in colours.items()))
    return obj, mtl


def test_screenshot(page: Any, tmp_path: Path) -> None:
    """The picture for the docs: the page after an OBJ + MTL upload, in the studio look."""
    obj, mtl = write_toy(tmp_path)
    open_page(page)
    assert change(page, lambda: page.set_input_files("#mesh-file", [str(obj), str(mtl)])) == "ok"
    assert page.locator("#parts-list .part").count() == 4
    # a second render of the mesh, parsed and on the GPU already: the time shown is a typical one
    assert change(page, lambda: m_box(page).fill("20")) == "ok"
    page.evaluate("document.activeElement.blur()")
    SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(SCREENSHOT))
    if os.environ.get("FACET_UPDATE_SCREENSHOT") == "1" or not DOCS_SCREENSHOT.exists():
        shutil.copyfile(SCREENSHOT, DOCS_SCREENSHOT)
