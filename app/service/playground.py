"""The playground: one static page (HTML/JS/CSS shipped as package data in ``app/static``) that
drives the HTTP API from a browser. No CDN, no build step.

``mount_playground(app)`` serves the page at ``/``, its assets under ``/playground/`` and the
scene defaults the page starts from at ``/playground/defaults.json`` (from ``app.scene``, so the
page never carries a second copy of them): the lecture's default scene, each named preset's scene
as the service resolves it (the page starts with ``DEFAULT_PRESET``, as ``facet thumbs`` does), and
the field limits.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

from fastapi import FastAPI
from fastapi.responses import HTMLResponse, JSONResponse
from starlette.staticfiles import StaticFiles

from app.scene import contract
from app.scene.presets import PRESETS
from app.settings import DEFAULT_CREASE_ANGLE, FORMATS

NO_CACHE = {"Cache-Control": "no-cache"}
DEFAULT_PRESET = "studio"  # issue 14 item 7: thumbnails and the playground look right by default
PRESET_LABELS = {
    "studio": ("Studio", "key, fill and rim lights, the isometric view, tone fit, sRGB output"),
}
LECTURE = (
    "Lecture", "no preset: the lecture's single light, the scene's own view, tone clamp, linear output"
)


def _index_html() -> str:
    return resources.files("app.service").joinpath("static", "index.html").read_text(encoding="utf-8")


def _preset(name: str) -> dict[str, Any]:
    label, description = PRESET_LABELS.get(name, (name.title(), ""))
    return {
        "label": label,
        "description": description,
        # every field as the service fills it for {"preset": name}: the page shows these values and
        # sends only what differs from them (with the preset's name)
        "scene": contract.Scene.model_validate({"preset": name}).model_dump(mode="json"),
    }


def defaults() -> dict[str, Any]:
    """What the page needs to know of the contract: the default scene (no preset: the lecture's
    look), the presets' scenes, the preset the page starts with and the field limits."""
    return {
        "scene": contract.Scene().model_dump(mode="json"),
        "preset": DEFAULT_PRESET,
        "presets": {name: _preset(name) for name in PRESETS},
        "lecture": {"label": LECTURE[0], "description": LECTURE[1]},
        "crease_angle": DEFAULT_CREASE_ANGLE,
        "formats": list(FORMATS),
        "depth_cue": contract.DepthCue().model_dump(mode="json"),
        "lights": {
            "directional": contract.DirectionalLight().model_dump(mode="json"),
            "point": contract.PointLight().model_dump(mode="json"),
        },
        "limits": {
            "max_exponent": contract.MAX_EXPONENT,
            "max_lights": contract.MAX_LIGHTS,
            "max_samples": contract.MAX_SAMPLES,
            "max_side": contract.MAX_SIDE,
            "max_crease_angle": 180.0,
        },
    }


def mount_playground(app: FastAPI) -> None:
    """Add the playground routes to ``app`` (once; a second call does nothing)."""
    if getattr(app.state, "playground", False):
        return
    app.state.playground = True
    page = _index_html()
    scene_defaults = defaults()

    async def index() -> HTMLResponse:
        return HTMLResponse(page, headers=NO_CACHE)

    async def playground_defaults() -> JSONResponse:
        return JSONResponse(scene_defaults, headers=NO_CACHE)

    app.add_api_route("/", index, methods=["GET"], include_in_schema=False)
    app.add_api_route(
        "/playground/defaults.json", playground_defaults, methods=["GET"], include_in_schema=False
    )
    app.mount("/playground", StaticFiles(packages=[("app.service", "static")], html=True), name="playground")
