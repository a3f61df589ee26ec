"""The routes of the HTTP API. Thin: validate the request, resolve the mesh (built-in name or
content hash, never a path or URL), ask the render pool, answer with a PNG and its cache headers.
Errors are JSON (app/service/errors.py); auth, the body limit and the access log are the edge
middleware (app/service/middleware.py); GET query parameters are parsed in app/service/query.py.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from typing import Any

from fastapi import Request, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.datastructures import UploadFile

from app.common.errors import FacetError
from app.plan.frame_plan import choose_target
from app.pool import ParseWork, RenderWork, SheetWork
from app.scene import Scene
from app.service.bounds import json_part
from app.service.errors import validation_error
from app.service.middleware import BodyAborted, authorized
from app.service.openapi import MESH_FILE, MESH_FORMAT, json_text, request_body
from app.service.query import QUERY_DOC, query_field, scene_from_query
from app.service.sheet import SheetRequest, sheet_columns, sheet_scenes
from app.service.state import HASH_RE, ResolvedMesh, Service, etag, if_none_match
from app.settings import FORMATS, MAX_SIBLINGS, VERSION, unavailable_formats


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class RenderRequest(_Strict):
    """JSON form of POST /v1/render."""

    mesh: str = Field(description="a built-in name (GET /v1/meshes) or the content hash of an uploaded mesh")
    scene: Scene = Field(default_factory=Scene)


async def _body_json(request: Request) -> bytes:
    body = await request.body()
    if not body:
        raise FacetError("the request body is empty", 422, "body")
    return body


async def _form(request: Request, service: Service) -> Any:
    limit = MAX_SIBLINGS
    try:
        form = await request.form(
            max_files=2 + limit, max_fields=4 + limit, max_part_size=service.settings.max_body_bytes
        )
    except BodyAborted:
        raise
    except Exception as exc:
        raise FacetError(f"invalid multipart body: {exc}", 422, "body") from None
    for key in set(form.keys()):
        if len(form.getlist(key)) > 1:
            raise FacetError(f"{key[:40]}: given more than once", 422, key[:40])
    return form


def _content_type(request: Request) -> str:
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind not in ("application/json", "multipart/form-data"):
        raise FacetError(
            f"Content-Type must be application/json or multipart/form-data, not '{kind[:40]}'",
            415,
            "content-type",
        )
    return kind


async def _uploaded_mesh(service: Service, form: Any, fields: set[str]) -> ResolvedMesh:
    """The ``mesh`` file part and the extra file parts it names (an OBJ's MTL, a glTF's buffers:
    each part named as the mesh refers to it); any other non-file field is an error."""
    if "mesh" not in form:
        raise FacetError("mesh: a mesh file part is required", 422, "mesh")
    siblings: dict[str, bytes] = {}
    for key in set(form.keys()) - fields - {"mesh"}:
        if not isinstance(form[key], UploadFile):
            raise FacetError(f"unknown form field '{key[:40]}'", 422, key[:40])
        siblings[key] = await form[key].read()
    fmt = form.get("format")
    return await service.upload(form["mesh"], fmt if isinstance(fmt, str) else None, siblings)


async def render_post(request: Request) -> Response:
    """Render one image: JSON {"mesh", "scene"} or multipart (``mesh`` file, ``scene`` JSON part)."""
    service: Service = request.app.state.service
    if _content_type(request) == "application/json":
        try:
            body = RenderRequest.model_validate_json(await _body_json(request))
        except ValidationError as exc:
            raise validation_error(exc) from None
        scene, mesh = body.scene, service.resolve(body.mesh)
    else:
        form = await _form(request, service)
        mesh = await _uploaded_mesh(service, form, {"scene", "format"})
        try:
            text = json_part(form.get("scene"), "scene", service.settings.max_json_bytes)
            scene = Scene.model_validate_json(text)
        except ValidationError as exc:
            raise validation_error(exc, "scene") from None
    return await _render(request, service, scene, mesh)


async def _render(request: Request, service: Service, scene: Scene, mesh: ResolvedMesh) -> Response:
    service.check_limits(scene)
    precision = choose_target(scene.output)[0]  # the framebuffer is part of what the image is
    tag = etag(mesh.ref.hash, scene.canonical_json(), f"png-{service.settings.compress_level}", precision)
    if if_none_match(request, tag):
        return service.not_modified(tag)
    reply = await service.run(request, RenderWork(scene), mesh)
    return service.png(reply, tag)


async def render_get(request: Request) -> Response:
    """Render a built-in (or uploaded, by hash) mesh; scene fields as flattened query parameters."""
    service: Service = request.app.state.service
    data, used = scene_from_query(request)
    try:
        scene = Scene.model_validate(data)
        service.check_limits(scene)
    except ValidationError as exc:
        error = validation_error(exc, "scene")
        raise FacetError(error.message, 422, query_field(error.field, used)) from None
    except FacetError as exc:
        raise FacetError(exc.message, exc.status, query_field(exc.field, used)) from None
    return await _render(request, service, scene, service.resolve(request.path_params["mesh"]))


async def render_sheet(request: Request) -> Response:
    """Several scenes of one mesh (``vary`` one field, or a list of ``variations``) -> one contact sheet."""
    service: Service = request.app.state.service
    mesh: ResolvedMesh | None = None
    if _content_type(request) == "application/json":
        raw: str | bytes = await _body_json(request)
    else:
        form = await _form(request, service)
        mesh = await _uploaded_mesh(service, form, {"sheet", "format"})
        raw = json_part(form.get("sheet"), "sheet", service.settings.max_json_bytes)
    try:
        sheet = SheetRequest.model_validate_json(raw)
    except ValidationError as exc:
        raise validation_error(exc) from None
    if mesh is None:
        if sheet.mesh is None:
            raise FacetError("mesh: name a built-in or an uploaded hash, or send a file", 422, "mesh")
        mesh = service.resolve(sheet.mesh)
    scenes = sheet_scenes(sheet, service.settings.max_sheet_tiles, service.check_limits)
    columns = sheet_columns(sheet, scenes, service.settings.max_pixels)
    canonical = json.dumps([s.canonical_json() for s in scenes])
    precision = choose_target(scenes[0].output)[0]
    tag = etag(mesh.ref.hash, canonical, f"png-{service.settings.compress_level}", f"{columns},{sheet.gap}",
               precision)
    if if_none_match(request, tag):
        return service.not_modified(tag)
    reply = await service.run(request, SheetWork(tuple(scenes), columns, sheet.gap), mesh)
    response = service.png(reply, tag)
    response.headers["X-Sheet"] = f"{len(scenes)} tiles, {columns} columns"
    return response


async def upload_mesh(request: Request) -> JSONResponse:
    """Upload a mesh file (multipart ``mesh``) without rendering; returns its hash for later requests."""
    service: Service = request.app.state.service
    if _content_type(request) != "multipart/form-data":
        raise FacetError("send the mesh as multipart/form-data (a 'mesh' file part)", 415, "content-type")
    form = await _form(request, service)
    mesh = await _uploaded_mesh(service, form, {"format"})
    reply = await service.run(request, ParseWork(), mesh)
    info = asdict(reply.mesh) if reply.mesh is not None else {}
    return JSONResponse({**info, "format": mesh.ref.file_type, "bytes": len(mesh.data or b"")}, 201)


async def list_meshes(request: Request) -> JSONResponse:
    service: Service = request.app.state.service
    builtin = [{**item, "hash": digest} for digest, item in service.builtins.values()]
    uploaded = [
        {**asdict(u.info), "format": u.file_type, "bytes": len(u.data)} for _, u in service.uploads.items()
    ]
    return JSONResponse({"builtin": builtin, "uploaded": uploaded, "formats": list(FORMATS),
                         "unavailable": unavailable_formats()})


async def mesh_info(request: Request) -> JSONResponse:
    """One mesh: a built-in (by name or hash) or an upload (by hash), with its parts and materials."""
    service: Service = request.app.state.service
    key = request.path_params["mesh"]
    for digest, item in service.builtins.values():
        if key in (item["name"], digest):
            return JSONResponse({**item, "hash": digest, "format": "ply", "parts": [], "notes": []})
    upload = service.uploads.get(key) if HASH_RE.fullmatch(key) else None
    if upload is None:
        raise FacetError(
            f"unknown mesh {json.dumps(key[:64])}: not a built-in nor an uploaded hash", 404, "mesh"
        )
    return JSONResponse({**asdict(upload.info), "format": upload.file_type, "bytes": len(upload.data)})


async def healthz(request: Request) -> JSONResponse:
    return JSONResponse({"status": "ok", "version": VERSION})


async def readyz(request: Request) -> JSONResponse:
    """Public: without the token (when one is set) only ``{"ready": ...}``; the pool's details
    (probe, queue, workers) need the token."""
    status = request.app.state.service.pool.status()
    body = status if authorized(request.scope) else {"ready": status["ready"]}
    return JSONResponse(body, 200 if status["ready"] else 503)


async def metrics(request: Request) -> Response:
    return Response(generate_latest(request.app.state.service.registry), media_type=CONTENT_TYPE_LATEST)


# path, endpoint, methods, tag, summary, OpenAPI extra
Route = tuple[str, Any, str, str, str, dict[str, Any] | None]


# every route of the API with its OpenAPI description
_GET_PARAMS = {
    "parameters": [
        {"name": "mesh", "in": "path", "required": True, "schema": {"type": "string"}},
        *QUERY_DOC,
    ]
}
ROUTES: list[Route] = [
    (
        "/v1/render",
        render_post,
        "POST",
        "render",
        "Render a mesh: an upload, a built-in or a hash",
        request_body(
            "RenderRequest", ["mesh"], mesh=MESH_FILE, scene=json_text("Scene"), format=MESH_FORMAT
        ),
    ),
    (
        "/v1/render/sheet",
        render_sheet,
        "POST",
        "render",
        "A contact sheet of several scenes of one mesh",
        request_body(
            "SheetRequest",
            ["mesh", "sheet"],
            mesh=MESH_FILE,
            sheet=json_text("SheetRequest, without mesh"),
        ),
    ),
    (
        "/v1/render/{mesh}",
        render_get,
        "GET,HEAD",
        "render",
        "Render a built-in mesh (cacheable GET)",
        _GET_PARAMS,
    ),
    ("/v1/meshes", list_meshes, "GET", "meshes", "Built-in and uploaded meshes", None),
    ("/v1/meshes/{mesh}", mesh_info, "GET", "meshes", "A mesh's counts, parts and materials", None),
    (
        "/v1/meshes",
        upload_mesh,
        "POST",
        "meshes",
        "Upload a mesh; answers its hash",
        request_body(None, ["mesh"], mesh=MESH_FILE, format=MESH_FORMAT),
    ),
    ("/healthz", healthz, "GET", "ops", "The process is alive (no auth)", None),
    (
        "/readyz",
        readyz,
        "GET",
        "ops",
        "A worker rendered a non-blank probe image recently (no auth; its details need the token)",
        None,
    ),
    ("/metrics", metrics, "GET", "ops", "Prometheus metrics", None),
]
