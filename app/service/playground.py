"""The playground: one static page (HTML/JS/CSS shipped as package data in ``app/static``) that
drives the HTTP API from a browser. No CDN, no build step.

``mount_playground(app)`` serves the page at ``/``, its assets under ``/playground/`` and the
scene defaults the page starts from at ``/playground/defaults.json`` (from ``app.scene``, so the
page never carries a second copy of them).
"""

from __future__ import annotations

from importlib import resources
from typing import Any

from fastapi import FastAPI
from fastapi.responses import HTMLResponse, JSONResponse
from starlette.staticfiles import StaticFiles

from app.scene import contract

NO_CACHE = {"Cache-Control": "no-cache"}


def _index_html() -> str:
    return resources.files("app.service").joinpath("static", "index.html").read_text(encoding="utf-8")


def defaults() -> dict[str, Any]:
    """What the page needs to know of the contract: the default scene and the field limits."""
    return {
        "scene": contract.Scene().model_dump(mode="json"),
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
