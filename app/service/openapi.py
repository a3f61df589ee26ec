"""The OpenAPI 3.1 document of the HTTP API, written for client generators as well as readers:
one operation id per route (``render``, ``render_builtin``, ``upload_mesh``...; FastAPI's defaults
are long and collide with HEAD), every path parameter declared, the multipart and JSON request
bodies (FastAPI cannot infer them from endpoints that read the request themselves), images as
binary content in each media type they are sent in, JSON answers and errors with their models,
and the bearer scheme when a token is configured. HEAD (of the cacheable GET) is served but left
out of the document: it is the GET without a body."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel

from app.image.encode import MEDIA_TYPES
from app.settings import ARCHIVE_FORMATS, FORMATS

Responses = dict[int | str, dict[str, Any]]

_ERROR = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}}
_ERRORS = {
    400: "malformed request",
    401: "a bearer token is required (when the server has one)",
    404: "unknown mesh",
    408: "the body did not arrive in time (then the connection is closed)",
    413: "body, mesh or image over a limit",
    415: "unsupported Content-Type or mesh format",
    422: "invalid request: the field at fault is named",
    429: "too many requests (Retry-After)",
    500: "internal error",
    503: "not rendered now: queue full, worker lost, shutting down (Retry-After)",
    504: "the render's deadline passed",
}
ERROR_RESPONSES: Responses = {
    status: {"description": f"{what} (JSON: status, message, the field at fault)", "content": _ERROR}
    for status, what in _ERRORS.items()
}
_BINARY = {"schema": {"type": "string", "format": "binary"}}


def _header(description: str) -> dict[str, Any]:
    return {"description": description, "schema": {"type": "string"}}


IMAGE_HEADERS = {
    "ETag": _header("strong validator of mesh, canonical scene (its format included) and renderer"),
    "Vary": _header("Accept, where the Accept header chose the format (output.format unset)"),
    "Cache-Control": _header("public, max-age=..."),
    "X-Render-Time": _header("seconds the worker spent"),
    "X-Shading": _header("the shading mode drawn (auto's choice)"),
    "X-Variant": _header("the shader variant and framebuffer precision"),
    "X-Precision": _header("the framebuffer's precision"),
    "X-Samples": _header("MSAA samples"),
    "X-Mesh-Hash": _header("sha256 of the mesh"),
}
IMAGE_RESPONSES: Responses = {
    200: {
        "description": "the image, in output.format, else in the type Accept prefers (AVIF, WebP, PNG)",
        "headers": IMAGE_HEADERS,
        "content": {media_type: _BINARY for media_type in MEDIA_TYPES.values()},
    },
    304: {"description": "not modified (If-None-Match matched the ETag)"},
    406: {"description": "no image type this render can be sent as is acceptable (Accept; JSON error)",
          "content": _ERROR},
    **ERROR_RESPONSES,
}
MESH_FILE = {"type": "string", "format": "binary",
             "description": "STL/OBJ/PLY/OFF/GLB/glTF/3MF file, or a .zip holding the mesh and its files"}
MESH_FORMAT = {"type": "string", "enum": [*FORMATS, *ARCHIVE_FORMATS],
               "description": "default: the file extension"}
MESH_ENTRY = {"type": "string",
              "description": "which mesh of a .zip (its name in it; also ?entry=); default: the only one"}
MESH_PARAMETER = {
    "name": "mesh",
    "in": "path",
    "required": True,
    "schema": {"type": "string"},
    "description": "a built-in name (GET /v1/meshes) or the sha256 of an uploaded mesh",
}
SIBLING_FILES = {
    "type": "string",
    "format": "binary",
    "description": "the files the mesh names (an OBJ's MTL, a glTF's buffers), each part's field name or "
    "file name being the name the mesh refers to it by; a part it does not refer to is a 422",
}


def json_responses(model: str, status: int = 200, description: str = "OK") -> Responses:
    """A JSON answer with the component schema ``model``, and the JSON errors."""
    body = {"application/json": {"schema": {"$ref": f"#/components/schemas/{model}"}}}
    return {status: {"description": description, "content": body}, **ERROR_RESPONSES}


def request_body(model: str | None, required: list[str], **parts: dict[str, Any]) -> dict[str, Any]:
    """OpenAPI request body: the JSON model (if any) or multipart with these parts (and any other
    file parts: the files the mesh names).

    A body with both forms is marked optional, though an empty one is a 422 (its description says
    so): openapi-python-client (0.29) writes ``body: A | B | Unset`` for a required body with two
    content types without importing ``Unset``, so the generated module does not import
    (openapi-generators/openapi-python-client#1451)."""
    content: dict[str, Any] = {}
    if model:
        content["application/json"] = {"schema": {"$ref": f"#/components/schemas/{model}"}}
    content["multipart/form-data"] = {
        "schema": {
            "type": "object",
            "required": required,
            "properties": parts,
            "additionalProperties": SIBLING_FILES,
        }
    }
    if model is None:
        return {"requestBody": {"required": True, "content": content}}
    described = "required: JSON or multipart (an empty body is a 422)"
    return {"requestBody": {"required": False, "description": described, "content": content}}


def json_text(what: str) -> dict[str, Any]:
    return {"type": "string", "description": f"the {what} as JSON"}


def install_openapi(app: FastAPI, models: list[type[BaseModel]], bearer: bool) -> None:
    """Replace ``app.openapi`` by a builder that adds ``models`` and (if ``bearer``) the auth scheme."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(
                title=app.title, version=app.version, description=app.description, routes=app.routes
            )
            components = schema.setdefault("components", {})
            schemas = components.setdefault("schemas", {})
            for model in models:
                model_schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
                schemas.update(model_schema.pop("$defs", {}))
                schemas[model.__name__] = model_schema
            if bearer:
                components["securitySchemes"] = {"bearer": {"type": "http", "scheme": "bearer"}}
                schema["security"] = [{"bearer": []}]
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
