"""The app factory of the HTTP API (FastAPI): the shared service state, the routes
(app/service/routes.py), the error handlers, the playground, the edge middleware, OpenAPI."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Response
from fastapi.responses import JSONResponse
from fastapi_offline import FastAPIOffline
from prometheus_client import disable_created_metrics
from pydantic import BaseModel

from app.service.admission import UploadBudget
from app.service.bodies import RESPONSE_MODELS
from app.service.errors import ErrorBody, install_error_handlers
from app.service.middleware import Edge, configure_access_log
from app.service.openapi import install_openapi
from app.service.playground import mount_playground
from app.service.route_table import ROUTES
from app.service.routes import RenderRequest
from app.service.sheet import SheetRequest
from app.service.state import Service
from app.settings import VERSION
from app.settings.service import Settings


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    disable_created_metrics()  # no *_created series: they double the /metrics text for nothing
    service = Service(settings)
    if settings.access_log:
        configure_access_log()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await asyncio.to_thread(service.load_builtins)
        service.pool.start()
        yield
        await asyncio.to_thread(service.pool.close)

    app = FastAPIOffline(  # Swagger UI's assets from the package: /docs works offline
        title="Facet",
        version=VERSION,
        description="Headless mesh renderer: Phong illumination, flat/Gouraud/Phong shading; "
        "PNG, WebP, AVIF or JPEG out.",
        lifespan=lifespan,
    )
    app.state.service = service
    for route in ROUTES:
        methods = [route.method, "HEAD"] if route.head else [route.method]
        for method in methods:
            app.add_api_route(
                route.path,
                route.endpoint,
                methods=[method],
                operation_id=route.operation_id if method == route.method else None,
                include_in_schema=method == route.method,
                summary=route.summary,
                tags=[route.tag],
                openapi_extra=route.extra,
                response_class=JSONResponse if route.answers_json else Response,
                responses=route.responses,
                status_code=route.status,
            )
    install_error_handlers(app)
    mount_playground(app)
    budget = UploadBudget(settings.upload_budget_bytes, settings.retry_after_s, service.registry)
    app.add_middleware(Edge, service=service, budget=budget)

    models: list[type[BaseModel]] = [RenderRequest, SheetRequest, ErrorBody, *RESPONSE_MODELS]
    install_openapi(app, models, bearer=settings.token() is not None)
    return app
