"""Every route of the HTTP API (handlers in app/service/routes.py) with its OpenAPI description:
the operation id a generated client names it by, its tag, its request body and its responses."""

from __future__ import annotations

from typing import Any, NamedTuple

from prometheus_client import CONTENT_TYPE_LATEST

from app.service.openapi import (
    ERROR_RESPONSES,
    IMAGE_RESPONSES,
    MESH_ENTRY,
    MESH_FILE,
    MESH_FORMAT,
    MESH_PARAMETER,
    Responses,
    json_responses,
    json_text,
    request_body,
)
from app.service.query import QUERY_DOC
from app.service.routes import (
    healthz,
    list_meshes,
    mesh_info,
    metrics,
    readyz,
    render_get,
    render_post,
    render_sheet,
    upload_mesh,
)


class Route(NamedTuple):
    """One route of the API with its OpenAPI description (``operation_id``: the name a generated
    client gives it; ``head``: HEAD is served too, left out of the document)."""

    path: str
    endpoint: Any
    method: str
    tag: str
    operation_id: str
    summary: str
    responses: Responses
    extra: dict[str, Any] | None = None
    status: int = 200
    head: bool = False

    @property
    def answers_json(self) -> bool:
        return "application/json" in self.responses[self.status].get("content", {})


_RENDER_BODY = request_body(
    "RenderRequest", ["mesh"], mesh=MESH_FILE, scene=json_text("Scene"), format=MESH_FORMAT, entry=MESH_ENTRY
)
_SHEET_BODY = request_body(
    "SheetRequest", ["mesh", "sheet"], mesh=MESH_FILE, sheet=json_text("SheetRequest, without mesh"),
    format=MESH_FORMAT, entry=MESH_ENTRY,
)
_READY = {
    **json_responses("Readiness"),
    503: {**json_responses("Readiness")[200], "description": "not ready (the same fields)"},
}
_METRICS = {200: {"description": "Prometheus text format", "content": {CONTENT_TYPE_LATEST: {
    "schema": {"type": "string"}}}}, **ERROR_RESPONSES}
ROUTES: list[Route] = [
    Route("/v1/render", render_post, "POST", "render", "render",
          "Render a mesh: an upload, a built-in or a hash", IMAGE_RESPONSES, _RENDER_BODY),
    Route("/v1/render/sheet", render_sheet, "POST", "render", "render_sheet",
          "A contact sheet of several scenes of one mesh", IMAGE_RESPONSES, _SHEET_BODY),
    Route("/v1/render/{mesh}", render_get, "GET", "render", "render_builtin",
          "Render a built-in or uploaded mesh (cacheable GET; HEAD too)", IMAGE_RESPONSES,
          {"parameters": [MESH_PARAMETER, *QUERY_DOC]}, head=True),
    Route("/v1/meshes", list_meshes, "GET", "meshes", "list_meshes", "Built-in and uploaded meshes",
          json_responses("MeshList")),
    Route("/v1/meshes/{mesh}", mesh_info, "GET", "meshes", "mesh_info",
          "A mesh's counts, parts and materials", json_responses("MeshInfo"),
          {"parameters": [MESH_PARAMETER]}),
    Route("/v1/meshes", upload_mesh, "POST", "meshes", "upload_mesh", "Upload a mesh; answers its hash",
          json_responses("MeshInfo", 201, "stored: its hash and counts"),
          request_body(None, ["mesh"], mesh=MESH_FILE, format=MESH_FORMAT, entry=MESH_ENTRY), status=201),
    Route("/healthz", healthz, "GET", "ops", "health", "The process is alive (no auth)",
          json_responses("Health")),
    Route("/readyz", readyz, "GET", "ops", "ready",
          "A worker rendered a non-blank probe image recently (no auth; its details need the token)", _READY),
    Route("/metrics", metrics, "GET", "ops", "metrics", "Prometheus metrics", _METRICS),
]
