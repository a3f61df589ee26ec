"""Shared fixtures: one Renderer per test session on the backend in $FACET_GL_BACKEND
(EGL by default; `make test` runs the GL suites a second time on OSMesa)."""

from __future__ import annotations

import os

import pytest

from app.renderer import Renderer


@pytest.fixture(scope="session")
def renderer() -> Renderer:
    r = Renderer(backend=os.environ.get("FACET_GL_BACKEND") or None)
    yield r
    r.release()
