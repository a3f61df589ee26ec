"""The HTTP API (FastAPI). Thin: validate the request, resolve the mesh (built-in name or content
hash, never a path or URL), ask the render pool, answer with a PNG and its cache headers.

Errors are JSON ``{"status", "message", "field", "request_id"}``. The body-size limit is enforced
on the byte stream (a chunked upload without Content-Length is cut off too).
"""

from __future__ import annotations

import asyncio
import hashlib
import hmac
import json
import logging
import re
import sys
import time
import uuid
from collections.abc import AsyncIterator, MutableMapping
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from typing import Any

from fastapi import FastAPI, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Histogram,
    disable_created_metrics,
    generate_latest,
)
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.datastructures import UploadFile
from starlette.exceptions import HTTPException

from . import RENDERER_VERSION, __version__
from .meshes import SUPPORTED_FORMATS, builtin_info, load_builtin
from .pool import ByteLRU, JobError, MeshRef, RenderPool
from .scene import Scene
from .settings import Settings

access_log = logging.getLogger("facet.access")
HASH_RE = re.compile(r"[0-9a-f]{64}")
REQUEST_ID_RE = re.compile(r"[A-Za-z0-9._-]{1,64}")
PNG = "image/png"


class ApiError(Exception):
    def __init__(
        self, status: int, message: str, field: str | None = None, headers: dict[str, str] | None = None
    ):
        super().__init__(message)
        self.status, self.message, self.field, self.headers = status, message, field, headers or {}


class _BodyTooLarge(Exception):
    pass


# ------------------------------------------------------------------------------ request models


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class RenderRequest(_Strict):
    """JSON form of POST /v1/render."""

    mesh: str = Field(description="a built-in name (GET /v1/meshes) or the sha256 of an uploaded mesh file")
    scene: Scene = Field(default_factory=Scene)


class SheetVary(_Strict):
    field: str = Field(pattern=r"^[a-z_]+(\.[a-z_0-9]+)*$", description="dotted scene path, e.g. material.m")
    values: list[Any] = Field(min_length=1, description="one tile per value")


class SheetRequest(_Strict):
    """POST /v1/render/sheet: one mesh, several scenes (a base scene plus per-tile changes)."""

    mesh: str | None = Field(None, description="built-in name or uploaded hash (multipart: the file part)")
    scene: dict[str, Any] = Field(default_factory=dict, description="the base scene")
    vary: SheetVary | None = Field(
        None, description="one field, several values (e.g. material.m: [1, 3, 11])"
    )
    variations: list[dict[str, Any]] | None = Field(None, description="partial scenes merged onto the base")
    columns: int | None = Field(None, ge=1, le=64, description="default: ceil(sqrt(tiles))")
    gap: int = Field(4, ge=0, le=256, description="pixels between tiles (background colour)")


@dataclass
class _Upload:
    data: bytes
    name: str
    file_type: str | None
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Mesh:
    ref: MeshRef
    data: bytes | None = None
    fresh_upload: bool = False  # not yet in the upload store (stored once a worker parsed it)


# ------------------------------------------------------------------------------------ helpers


def _loc(loc: tuple[Any, ...]) -> str:
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def _validation_error(exc: ValidationError, prefix: str = "") -> ApiError:
    errors = []
    for err in exc.errors():
        where = _loc(tuple(err["loc"]))
        errors.append((f"{prefix}.{where}" if prefix and where else prefix or where or "body", err["msg"]))
    message = "; ".join(f"{f}: {m}" for f, m in errors[:5])
    return ApiError(422, message, errors[0][0] if errors else None)


def _deep_merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in extra.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def _nested(path: str, value: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    node = out
    parts = path.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def _etag(*parts: str) -> str:
    """Strong validator: mesh hash, canonical scene(s), PNG settings and app.RENDERER_VERSION."""
    digest = hashlib.sha256("\n".join((*parts, RENDERER_VERSION)).encode()).hexdigest()
    return f'"{digest[:32]}"'


def _matches(request: Request, etag: str) -> bool:
    header = request.headers.get("if-none-match")
    if not header:
        return False
    tags = [t.strip().removeprefix("W/") for t in header.split(",")]
    return "*" in tags or etag in tags


# ------------------------------------------------------------------------- GET query parameters

ALIASES = {
    **{k: f"material.{k}" for k in ("ka", "kd", "ks", "m", "diffuse_color", "specular_color")},
    "od": "material.diffuse_color",
    "os": "material.specular_color",
    "color": "material.diffuse_color",
    **{
        k: f"camera.{k}" for k in ("azimuth", "elevation", "fov", "projection", "zoom", "eye", "target", "up")
    },
    **{
        k: f"output.{k}"
        for k in ("width", "height", "samples", "tone", "log_k", "bits", "transparent", "srgb")
    },
    "background": "output.background",
    **{k: k for k in ("ambient", "shading", "specular_model", "viewer", "error_budget", "coordinates")},
}


def _param(name: str, description: str, schema: dict[str, Any] | None = None) -> dict[str, Any]:
    return {
        "name": name,
        "in": "query",
        "required": False,
        "schema": schema or {"type": "string"},
        "description": description,
    }


QUERY_DOC = [_param(k, f"scene.{v}") for k, v in ALIASES.items()] + [
    _param(
        "light",
        "repeatable: dir:x,y,z[:r,g,b] or point:x,y,z[:r,g,b[:c1,c2,c3]]; replaces the lights",
        {"type": "array", "items": {"type": "string"}},
    ),
    _param("scene", "a whole scene as JSON; the other parameters override its fields"),
    _param("<path>", "any other scene field by its dotted path, e.g. depth_cue.s_back=0.3"),
]


def _reject_constant(text: str) -> Any:
    raise ValueError(f"{text} is not allowed")


def _query_value(text: str) -> Any:
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except ValueError:
        if "," in text:
            return [_query_value(p) for p in text.split(",")]
        return text


def _scene_from_query(request: Request) -> tuple[dict[str, Any], dict[str, str]]:
    """Flattened query parameters -> scene dict, and the map scene path -> parameter name."""
    from .cli import CliError, parse_light

    data: dict[str, Any] = {}
    used: dict[str, str] = {}
    seen: set[str] = set()
    lights = []
    for key, value in request.query_params.multi_items():
        if key == "light":
            try:
                lights.append(parse_light(value))
            except CliError as exc:
                raise ApiError(422, str(exc).replace("--light", "light"), "light") from None
            continue
        if key in seen:
            raise ApiError(422, f"{key}: given more than once", key)
        seen.add(key)
        if key == "scene":
            try:
                base = json.loads(value, parse_constant=_reject_constant)
            except ValueError as exc:
                raise ApiError(422, f"scene: invalid JSON ({exc})", "scene") from None
            if not isinstance(base, dict):
                raise ApiError(422, "scene: expected a JSON object", "scene")
            data = _deep_merge(base, data)
            continue
        path = ALIASES.get(key, key)
        if not re.fullmatch(r"[a-z_]+(\.[a-z_0-9]+)*", path):
            raise ApiError(422, f"{key[:40]}: unknown scene parameter", key[:40])
        used[path] = key
        data = _deep_merge(data, _nested(path, _query_value(value)))
    if lights:
        data["lights"] = lights
        used["lights"] = "light"
    return data, used


def _query_field(field_name: str | None, used: dict[str, str]) -> str | None:
    if not field_name:
        return field_name
    path = field_name.removeprefix("scene.")
    for candidate, key in sorted(used.items(), key=lambda kv: -len(kv[0])):
        if path == candidate or path.startswith(candidate + ".") or path.startswith(candidate + "["):
            return key
    return path


# ---------------------------------------------------------------------------------- the service


class Service:
    """What the endpoints share: settings, the pool, the upload store, metrics."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.registry = CollectorRegistry()
        self.pool = RenderPool(settings, self.registry)
        self.uploads: ByteLRU[_Upload] = ByteLRU(settings.upload_cache_bytes)
        self.builtins: dict[str, tuple[str, dict[str, Any]]] = {}
        self.requests = Counter(
            "facet_http_requests",
            "HTTP requests by route and status",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "facet_http_request_seconds", "HTTP request time by route", ["route"], registry=self.registry
        )

    def load_builtins(self) -> None:
        for item in builtin_info():
            self.builtins[item["name"]] = (load_builtin(item["name"]).content_hash, item)

    def check_limits(self, scene: Scene, prefix: str = "scene") -> None:
        s, out = self.settings, scene.output
        if out.width * out.height > s.max_pixels:
            raise ApiError(
                422,
                f"{prefix}.output: {out.width}x{out.height} is over the limit of {s.max_pixels} pixels",
                f"{prefix}.output.width",
            )
        if len(scene.lights) > s.max_lights:
            raise ApiError(
                422,
                f"{prefix}.lights: {len(scene.lights)} lights, the limit is {s.max_lights}",
                f"{prefix}.lights",
            )
        if out.samples > s.max_samples:
            raise ApiError(
                422,
                f"{prefix}.output.samples: {out.samples}, the limit is {s.max_samples}",
                f"{prefix}.output.samples",
            )

    def resolve(self, name: str, where: str = "mesh") -> _Mesh:
        """A built-in name or the hash of an uploaded mesh; nothing else (no paths, no URLs)."""
        if name in self.builtins:
            digest, item = self.builtins[name]
            if item["triangles"] > self.settings.max_triangles:
                raise ApiError(
                    413,
                    f"{name} has {item['triangles']} triangles, over the limit of "
                    f"{self.settings.max_triangles}",
                    where,
                )
            return _Mesh(MeshRef(digest, "builtin", name))
        upload = self.uploads.get(name) if HASH_RE.fullmatch(name) else None
        if upload is None:
            shown = json.dumps(name[:64])
            raise ApiError(
                404,
                f"unknown mesh {shown}: not a built-in ({', '.join(self.builtins)}) "
                "nor the hash of an uploaded mesh",
                where,
            )
        return _Mesh(MeshRef(name, "upload", upload.name, upload.file_type), upload.data)

    async def upload(self, part: Any, file_type: str | None) -> _Mesh:
        if not isinstance(part, UploadFile):
            raise ApiError(422, "mesh: expected a file part", "mesh")
        data = await part.read()
        if not data:
            raise ApiError(422, "mesh: the file is empty", "mesh")
        filename = (part.filename or "mesh").replace("\\", "/").rsplit("/", 1)[-1]
        stem, dot, ext = filename.rpartition(".")
        kind = (file_type or (ext if dot else "")).strip().lower().lstrip(".") or None
        if kind is not None and kind not in SUPPORTED_FORMATS:
            raise ApiError(
                415,
                f"mesh: unsupported format '{kind[:20]}'; supported: {', '.join(SUPPORTED_FORMATS)}",
                "mesh",
            )
        digest = await asyncio.to_thread(lambda: hashlib.sha256(data).hexdigest())
        name = re.sub(r"[^A-Za-z0-9._-]", "_", (stem if dot else filename))[:64] or "mesh"
        known = self.uploads.get(digest)
        if known is not None:
            return _Mesh(MeshRef(digest, "upload", known.name, known.file_type), known.data)
        return _Mesh(MeshRef(digest, "upload", name, kind), data, fresh_upload=True)

    async def run(self, request: Request, kind: str, payload: dict[str, Any], mesh: _Mesh) -> dict[str, Any]:
        try:
            reply = await self.pool.submit(kind, payload, mesh.ref, mesh.data)
        except JobError as exc:
            raise ApiError(exc.status, exc.message, exc.field, exc.headers) from None
        if mesh.fresh_upload and mesh.data is not None:
            self.uploads.put(
                mesh.ref.hash,
                _Upload(mesh.data, mesh.ref.name, mesh.ref.file_type, reply["mesh"]),
                len(mesh.data),
            )
        request.state.render_s = (reply.get("timings") or {}).get("total")
        return reply

    def not_modified(self, etag: str) -> Response:
        self.pool.metrics.cache_hits.labels("etag").inc()
        return Response(status_code=304, headers={"ETag": etag, "Cache-Control": self.cache_control()})

    def cache_control(self) -> str:
        return f"public, max-age={self.settings.cache_max_age_s}"

    def png(self, reply: dict[str, Any], etag: str) -> Response:
        total = float((reply.get("timings") or {}).get("total", 0.0))
        headers = {
            "ETag": etag,
            "Cache-Control": self.cache_control(),
            "X-Render-Time": f"{total:.4f}",
            "X-Shading": str(reply.get("shading")),
            "X-Variant": str(reply.get("variant")),
            "X-Samples": str(reply.get("samples")),
            "X-Mesh-Hash": str(reply["mesh"]["hash"]),
            "X-Retried": "1" if reply.get("retried") else "0",
        }
        return Response(reply["png"], media_type=PNG, headers=headers)


# ------------------------------------------------------------------------------------- endpoints


async def _body_json(request: Request) -> bytes:
    body = await request.body()
    if not body:
        raise ApiError(422, "the request body is empty", "body")
    return body


async def _form(request: Request, service: Service) -> Any:
    try:
        form = await request.form(max_files=2, max_fields=4, max_part_size=service.settings.max_body_bytes)
    except _BodyTooLarge:
        raise
    except Exception as exc:
        raise ApiError(422, f"invalid multipart body: {exc}", "body") from None
    for key in set(form.keys()):
        if len(form.getlist(key)) > 1:
            raise ApiError(422, f"{key[:40]}: given more than once", key[:40])
    return form


def _content_type(request: Request) -> str:
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind not in ("application/json", "multipart/form-data"):
        raise ApiError(
            415,
            f"Content-Type must be application/json or multipart/form-data, not '{kind[:40]}'",
            "content-type",
        )
    return kind


def _json_part(value: Any, name: str) -> str | bytes:
    if isinstance(value, UploadFile):
        return value.file.read()
    return value


async def render_post(request: Request) -> Response:
    """Render one image: JSON {"mesh", "scene"} or multipart (``mesh`` file, ``scene`` JSON part)."""
    service: Service = request.app.state.service
    if _content_type(request) == "application/json":
        try:
            body = RenderRequest.model_validate_json(await _body_json(request))
        except ValidationError as exc:
            raise _validation_error(exc) from None
        scene, mesh = body.scene, service.resolve(body.mesh)
    else:
        form = await _form(request, service)
        unknown = set(form.keys()) - {"mesh", "scene", "format"}
        if unknown:
            raise ApiError(422, f"unknown form field '{sorted(unknown)[0][:40]}'", sorted(unknown)[0][:40])
        if "mesh" not in form:
            raise ApiError(422, "mesh: a mesh file part is required", "mesh")
        fmt = form.get("format")
        mesh = await service.upload(form["mesh"], fmt if isinstance(fmt, str) else None)
        try:
            scene = Scene.model_validate_json(_json_part(form.get("scene") or "{}", "scene"))
        except ValidationError as exc:
            raise _validation_error(exc, "scene") from None
    return await _render(request, service, scene, mesh)


async def _render(request: Request, service: Service, scene: Scene, mesh: _Mesh) -> Response:
    service.check_limits(scene)
    etag = _etag(mesh.ref.hash, scene.canonical_json(), f"png-{service.settings.compress_level}")
    if _matches(request, etag):
        return service.not_modified(etag)
    reply = await service.run(request, "render", {"scene": scene}, mesh)
    return service.png(reply, etag)


async def render_get(request: Request) -> Response:
    """Render a built-in (or uploaded, by hash) mesh; scene fields as flattened query parameters."""
    service: Service = request.app.state.service
    data, used = _scene_from_query(request)
    try:
        scene = Scene.model_validate(data)
        service.check_limits(scene)
    except ValidationError as exc:
        error = _validation_error(exc, "scene")
        raise ApiError(422, error.message, _query_field(error.field, used)) from None
    except ApiError as exc:
        raise ApiError(exc.status, exc.message, _query_field(exc.field, used)) from None
    return await _render(request, service, scene, service.resolve(request.path_params["mesh"]))


async def render_sheet(request: Request) -> Response:
    """Several scenes of one mesh (``vary`` one field, or a list of ``variations``) -> one contact sheet."""
    service: Service = request.app.state.service
    mesh: _Mesh | None = None
    if _content_type(request) == "application/json":
        raw: str | bytes = await _body_json(request)
    else:
        form = await _form(request, service)
        if "mesh" not in form:
            raise ApiError(422, "mesh: a mesh file part is required", "mesh")
        fmt = form.get("format")
        mesh = await service.upload(form["mesh"], fmt if isinstance(fmt, str) else None)
        raw = _json_part(form.get("sheet") or "{}", "sheet")
    try:
        sheet = SheetRequest.model_validate_json(raw)
    except ValidationError as exc:
        raise _validation_error(exc) from None
    if mesh is None:
        if sheet.mesh is None:
            raise ApiError(422, "mesh: name a built-in or an uploaded hash, or send a file", "mesh")
        mesh = service.resolve(sheet.mesh)
    scenes = _sheet_scenes(service, sheet)
    columns = sheet.columns or max(1, round(len(scenes) ** 0.5 + 0.4999))
    columns = min(columns, len(scenes))
    rows = -(-len(scenes) // columns)
    out = scenes[0].output
    width, height = (
        columns * out.width + (columns - 1) * sheet.gap,
        rows * out.height + (rows - 1) * sheet.gap,
    )
    if width * height > service.settings.max_pixels:
        raise ApiError(
            422,
            f"the sheet would be {width}x{height}, over the limit of {service.settings.max_pixels} pixels",
            "variations",
        )
    canonical = json.dumps([s.canonical_json() for s in scenes])
    etag = _etag(mesh.ref.hash, canonical, f"png-{service.settings.compress_level}", f"{columns},{sheet.gap}")
    if _matches(request, etag):
        return service.not_modified(etag)
    reply = await service.run(
        request, "sheet", {"scenes": scenes, "columns": columns, "gap": sheet.gap}, mesh
    )
    response = service.png(reply, etag)
    response.headers["X-Sheet"] = f"{len(scenes)} tiles, {columns} columns"
    return response


def _sheet_scenes(service: Service, sheet: SheetRequest) -> list[Scene]:
    if (sheet.vary is None) == (sheet.variations is None):
        raise ApiError(422, "give exactly one of vary or variations", "vary")
    if sheet.vary is not None:
        changes = [_nested(sheet.vary.field, v) for v in sheet.vary.values]
        where = "vary.values"
    else:
        changes, where = list(sheet.variations or []), "variations"
    if not changes or len(changes) > service.settings.max_sheet_tiles:
        raise ApiError(422, f"{where}: 1 to {service.settings.max_sheet_tiles} tiles", where)
    scenes: list[Scene] = []
    for i, change in enumerate(changes):
        try:
            scene = Scene.model_validate(_deep_merge(sheet.scene, change))
        except ValidationError as exc:
            raise _validation_error(exc, f"{where}[{i}]") from None
        service.check_limits(scene, f"{where}[{i}]")
        if scenes and scene.output != scenes[0].output:
            raise ApiError(
                422, f"{where}[{i}]: every tile must have the same output settings", f"{where}[{i}].output"
            )
        scenes.append(scene)
    return scenes


async def upload_mesh(request: Request) -> JSONResponse:
    """Upload a mesh file (multipart ``mesh``) without rendering; returns its hash for later requests."""
    service: Service = request.app.state.service
    if _content_type(request) != "multipart/form-data":
        raise ApiError(415, "send the mesh as multipart/form-data (a 'mesh' file part)", "content-type")
    form = await _form(request, service)
    if "mesh" not in form:
        raise ApiError(422, "mesh: a mesh file part is required", "mesh")
    fmt = form.get("format")
    mesh = await service.upload(form["mesh"], fmt if isinstance(fmt, str) else None)
    reply = await service.run(request, "parse", {}, mesh)
    return JSONResponse({**reply["mesh"], "format": mesh.ref.file_type, "bytes": len(mesh.data or b"")}, 201)


async def list_meshes(request: Request) -> JSONResponse:
    service: Service = request.app.state.service
    builtin = [{**item, "hash": digest} for digest, item in service.builtins.values()]
    uploaded = [{**u.info, "format": u.file_type, "bytes": len(u.data)} for _, u in service.uploads.items()]
    return JSONResponse({"builtin": builtin, "uploaded": uploaded, "formats": list(SUPPORTED_FORMATS)})


async def healthz(request: Request) -> JSONResponse:
    return JSONResponse({"status": "ok", "version": __version__})


async def readyz(request: Request) -> JSONResponse:
    status = request.app.state.service.pool.status()
    return JSONResponse(status, 200 if status["ready"] else 503)


async def metrics(request: Request) -> Response:
    return Response(generate_latest(request.app.state.service.registry), media_type=CONTENT_TYPE_LATEST)


# ------------------------------------------------------------------- the edge: auth, limits, logs


def _error_body(error: ApiError, request_id: str | None) -> dict[str, Any]:
    return {"status": error.status, "message": error.message, "field": error.field, "request_id": request_id}


class Edge:
    """Pure ASGI middleware: request id, bearer auth, the body limit on the stream, the JSON access
    log line and the request metrics."""

    def __init__(self, app: Any, service: Service):
        self.app, self.service = app, service
        self.token = service.settings.token()

    def _gate(self, path: str, headers: dict[str, str]) -> ApiError | None:
        if self.token is not None and path != "/healthz":
            given = headers.get("authorization", "")
            scheme, _, credential = given.partition(" ")
            if scheme.lower() != "bearer" or not hmac.compare_digest(
                credential.strip().encode(), self.token.encode()
            ):
                return ApiError(
                    401,
                    "a valid bearer token is required (Authorization: Bearer ...)",
                    "authorization",
                    {"WWW-Authenticate": "Bearer"},
                )
        declared = headers.get("content-length", "")
        limit = self.service.settings.max_body_bytes
        if declared.isdigit() and int(declared) > limit:
            return ApiError(
                413, f"the request body ({declared} bytes) is over the limit of {limit} bytes", "body"
            )
        return None

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        request_id = headers.get("x-request-id", "")
        if not REQUEST_ID_RE.fullmatch(request_id):
            request_id = uuid.uuid4().hex[:16]
        state = scope.setdefault("state", {})
        state["request_id"] = request_id
        sent = {"status": 500, "bytes": 0, "started": False}
        limit, received = self.service.settings.max_body_bytes, 0

        async def send_logged(message: MutableMapping[str, Any]) -> None:
            if message["type"] == "http.response.start":
                sent["status"], sent["started"] = message["status"], True
                message = {
                    **message,
                    "headers": [*message.get("headers", []), (b"x-request-id", request_id.encode())],
                }
            elif message["type"] == "http.response.body":
                sent["bytes"] = int(sent["bytes"]) + len(message.get("body", b""))
            await send(message)

        async def receive_limited() -> dict[str, Any]:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    raise _BodyTooLarge
            return message

        async def answer(error: ApiError) -> None:
            response = JSONResponse(_error_body(error, request_id), error.status, headers=error.headers)
            await response(scope, receive, send_logged)

        try:
            error = self._gate(scope.get("path", ""), headers)
            if error is not None:
                await answer(error)
            else:
                await self.app(scope, receive_limited, send_logged)
        except _BodyTooLarge:
            if not sent["started"]:
                await answer(ApiError(413, f"the request body is over the limit of {limit} bytes", "body"))
        finally:
            self._record(scope, state, sent, request_id, time.perf_counter() - start)

    def _record(
        self, scope: dict[str, Any], state: dict[str, Any], sent: dict[str, Any], rid: str, elapsed: float
    ):
        route = scope.get("route")
        label = getattr(route, "path", None) or "unmatched"
        self.service.requests.labels(scope.get("method", ""), label, str(sent["status"])).inc()
        self.service.latency.labels(label).observe(elapsed)
        if not self.service.settings.access_log:
            return
        render = state.get("render_s")
        line = {
            "ts": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime())
            + f".{int(time.time() * 1000) % 1000:03d}Z",
            "id": rid,
            "method": scope.get("method"),
            "path": scope.get("path"),
            "query": scope.get("query_string", b"").decode("latin-1")[:200] or None,
            "status": sent["status"],
            "bytes": sent["bytes"],
            "ms": round(elapsed * 1000, 2),
            "render_ms": None if render is None else round(float(render) * 1000, 2),
            "client": (scope.get("client") or ("", 0))[0],
        }
        access_log.info(json.dumps(line, separators=(",", ":")))


# --------------------------------------------------------------------------------------- the app

PNG_RESPONSE: dict[int | str, dict[str, Any]] = {200: {"content": {PNG: {}}, "description": "the PNG image"}}
MESH_FILE = {"type": "string", "format": "binary", "description": "STL/OBJ/PLY/OFF/GLB/glTF file"}
MESH_FORMAT = {
    "type": "string",
    "enum": list(SUPPORTED_FORMATS),
    "description": "default: the file extension",
}


def _body(model: str | None, required: list[str], **parts: dict[str, Any]) -> dict[str, Any]:
    """OpenAPI request body: the JSON model (if any) or multipart with these parts."""
    content: dict[str, Any] = {}
    if model:
        content["application/json"] = {"schema": {"$ref": f"#/components/schemas/{model}"}}
    content["multipart/form-data"] = {"schema": {"type": "object", "required": required, "properties": parts}}
    return {"requestBody": {"required": True, "content": content}}


def _json_text(what: str) -> dict[str, Any]:
    return {"type": "string", "description": f"the {what} as JSON"}


def _json_error_handlers(app: FastAPI) -> None:
    def respond(request: Request, error: ApiError) -> JSONResponse:
        rid = getattr(request.state, "request_id", None)
        return JSONResponse(_error_body(error, rid), error.status, headers=error.headers)

    @app.exception_handler(ApiError)
    async def api_error(request: Request, exc: ApiError) -> JSONResponse:
        return respond(request, exc)

    @app.exception_handler(HTTPException)
    async def http_error(request: Request, exc: HTTPException) -> JSONResponse:
        return respond(request, ApiError(exc.status_code, str(exc.detail), None, dict(exc.headers or {})))

    @app.exception_handler(Exception)
    async def internal_error(request: Request, exc: Exception) -> JSONResponse:
        logging.getLogger("facet.api").exception("unhandled error")
        return respond(request, ApiError(500, f"internal error: {type(exc).__name__}"))

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {"loc": (), "msg": "invalid request"}
        return respond(request, ApiError(422, str(first["msg"]), _loc(tuple(first["loc"])) or None))


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    disable_created_metrics()  # no *_created series: they double the /metrics text for nothing
    service = Service(settings)
    if settings.access_log and not access_log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(message)s"))
        access_log.addHandler(handler)
        access_log.setLevel(logging.INFO)
        access_log.propagate = False

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await asyncio.to_thread(service.load_builtins)
        service.pool.start()
        yield
        await asyncio.to_thread(service.pool.close)

    app = FastAPI(
        title="Facet",
        version=__version__,
        description="Headless mesh renderer: Phong illumination, flat/Gouraud/Phong shading, PNG out.",
        lifespan=lifespan,
    )
    app.state.service = service
    get_params = {
        "parameters": [
            {"name": "mesh", "in": "path", "required": True, "schema": {"type": "string"}},
            *QUERY_DOC,
        ]
    }
    routes: list[tuple[str, Any, str, str, str, dict[str, Any] | None]] = [
        (
            "/v1/render",
            render_post,
            "POST",
            "render",
            "Render a mesh: an upload, a built-in or a hash",
            _body("RenderRequest", ["mesh"], mesh=MESH_FILE, scene=_json_text("Scene"), format=MESH_FORMAT),
        ),
        (
            "/v1/render/sheet",
            render_sheet,
            "POST",
            "render",
            "A contact sheet of several scenes of one mesh",
            _body(
                "SheetRequest",
                ["mesh", "sheet"],
                mesh=MESH_FILE,
                sheet=_json_text("SheetRequest, without mesh"),
            ),
        ),
        (
            "/v1/render/{mesh}",
            render_get,
            "GET,HEAD",
            "render",
            "Render a built-in mesh (cacheable GET)",
            get_params,
        ),
        ("/v1/meshes", list_meshes, "GET", "meshes", "Built-in and uploaded meshes", None),
        (
            "/v1/meshes",
            upload_mesh,
            "POST",
            "meshes",
            "Upload a mesh; answers its hash",
            _body(None, ["mesh"], mesh=MESH_FILE, format=MESH_FORMAT),
        ),
        ("/healthz", healthz, "GET", "ops", "The process is alive (no auth)", None),
        ("/readyz", readyz, "GET", "ops", "A worker rendered a non-blank probe image recently", None),
        ("/metrics", metrics, "GET", "ops", "Prometheus metrics", None),
    ]
    for path, endpoint, method, tag, summary, extra in routes:
        image = path.startswith("/v1/render")
        app.add_api_route(
            path,
            endpoint,
            methods=method.split(","),
            summary=summary,
            tags=[tag],
            openapi_extra=extra,
            response_class=Response if image or path == "/metrics" else JSONResponse,
            responses=PNG_RESPONSE if image else None,
            status_code=201 if endpoint is upload_mesh else 200,
        )
    _json_error_handlers(app)
    from .playground import mount_playground  # the static page at / that drives this API

    mount_playground(app)
    app.add_middleware(Edge, service=service)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(
                title=app.title, version=app.version, description=app.description, routes=app.routes
            )
            components = schema.setdefault("components", {})
            schemas = components.setdefault("schemas", {})
            for model in (RenderRequest, SheetRequest):
                model_schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
                schemas.update(model_schema.pop("$defs", {}))
                schemas[model.__name__] = model_schema
            if settings.token() is not None:
                components["securitySchemes"] = {"bearer": {"type": "http", "scheme": "bearer"}}
                schema["security"] = [{"bearer": []}]
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
