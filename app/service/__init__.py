"""The HTTP service (FastAPI): routes, errors, OpenAPI, query parsing, the edge middleware, the
connection guard, the playground. It renders through app.pool only."""

from app.service.app import create_app

__all__ = ["create_app"]
