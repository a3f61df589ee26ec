"""The OpenAPI document of the HTTP API: multipart and JSON request bodies (FastAPI cannot infer
them from endpoints that read the request themselves), the PNG response, the request models'
JSON schemas as components, and the bearer scheme when a token is configured."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel

from app.service.state import PNG
from app.settings import FORMATS, FORMATS_SHOWN

_ERROR = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorBody"}}}
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    "4XX": {"description": "refused: status, message, the field at fault", "content": _ERROR},
    "5XX": {"description": "not rendered (worker lost, deadline, queue full)", "content": _ERROR},
}
PNG_RESPONSES: dict[int | str, dict[str, Any]] = {
    200: {"content": {PNG: {}}, "description": "the PNG image"},
    304: {"description": "not modified (If-None-Match matched the ETag)"},
}
MESH_FILE = {"type": "string", "format": "binary", "description": f"{FORMATS_SHOWN} file"}
MESH_FORMAT = {
    "type": "string",
    "enum": list(FORMATS),
    "description": "default: the file extension",
}


def request_body(model: str | None, required: list[str], **parts: dict[str, Any]) -> dict[str, Any]:
    """OpenAPI request body: the JSON model (if any) or multipart with these parts."""
    content: dict[str, Any] = {}
    if model:
        content["application/json"] = {"schema": {"$ref": f"#/components/schemas/{model}"}}
    content["multipart/form-data"] = {"schema": {"type": "object", "required": required, "properties": parts}}
    return {"requestBody": {"required": True, "content": content}}


def json_text(what: str) -> dict[str, Any]:
    return {"type": "string", "description": f"the {what} as JSON"}



def responses_for(path: str) -> dict[int | str, dict[str, Any]]:
    """The documented responses of a route: its success, and JSON errors for every 4xx and 5xx."""
    if path.startswith("/v1/render"):
        return {**PNG_RESPONSES, **ERROR_RESPONSES}
    if path == "/readyz":
        status = {"application/json": {"schema": {"type": "object"}}}
        return {**ERROR_RESPONSES, 503: {"description": "not ready (the same fields)", "content": status}}
    return dict(ERROR_RESPONSES)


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
