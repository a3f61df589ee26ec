"""Errors of the HTTP API: every error is a ``FacetError`` (app/common/errors.py: one-line
message, status, the field at fault, headers); pydantic errors are turned into one, and the
handlers answer every error as JSON ``{"status", "message", "field", "request_id"}``."""

from __future__ import annotations

import logging
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, ValidationError
from starlette.exceptions import HTTPException

from app.common.errors import FacetError


class ErrorBody(BaseModel):
    """Every error answer (JSON)."""

    status: int
    message: str
    field: str | None
    request_id: str | None


def loc_text(loc: tuple[Any, ...]) -> str:
    """A pydantic error location as a dotted path: ``("lights", 0, "color")`` -> ``lights[0].color``."""
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def validation_error(exc: ValidationError, prefix: str = "") -> FacetError:
    errors = []
    for err in exc.errors():
        where = loc_text(tuple(err["loc"]))
        errors.append((f"{prefix}.{where}" if prefix and where else prefix or where or "body", err["msg"]))
    message = "; ".join(f"{f}: {m}" for f, m in errors[:5])
    return FacetError(message, 422, errors[0][0] if errors else None)


def error_body(error: FacetError, request_id: str | None) -> dict[str, Any]:
    return {"status": error.status, "message": error.message, "field": error.field, "request_id": request_id}


def error_response(error: FacetError, request_id: str | None) -> JSONResponse:
    return JSONResponse(error_body(error, request_id), error.status, headers=error.headers)


def install_error_handlers(app: FastAPI) -> None:
    def respond(request: Request, error: FacetError) -> JSONResponse:
        return error_response(error, getattr(request.state, "request_id", None))

    @app.exception_handler(FacetError)
    async def facet_error(request: Request, exc: FacetError) -> JSONResponse:
        return respond(request, exc)

    @app.exception_handler(HTTPException)
    async def http_error(request: Request, exc: HTTPException) -> JSONResponse:
        return respond(request, FacetError(str(exc.detail), exc.status_code, None, dict(exc.headers or {})))

    @app.exception_handler(Exception)
    async def internal_error(request: Request, exc: Exception) -> JSONResponse:
        logging.getLogger("facet.api").exception("unhandled error")
        return respond(request, FacetError(f"internal error: {type(exc).__name__}", 500))

    @app.exception_handler(RequestValidationError)
    async def request_validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {"loc": (), "msg": "invalid request"}
        return respond(request, FacetError(str(first["msg"]), 422, loc_text(tuple(first["loc"])) or None))
