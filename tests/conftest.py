"""Shared fixtures: one GLRenderer per test session on the backend in $FACET_GL_BACKEND
(EGL by default; `make test` runs the GL suites a second time on OSMesa)."""

from __future__ import annotations

import os

import pytest

from app.gpu import GLRenderer


def pytest_sessionfinish(session, exitstatus) -> None:
    """FACET_ERROR_REPORT=file.json: write every image comparison's error statistics there."""
    target = os.environ.get("FACET_ERROR_REPORT")
    if target:
        import json

        from tests.imagecheck import RECORDED

        with open(target, "w") as handle:
            json.dump(RECORDED, handle, indent=1)


@pytest.fixture(scope="session")
def renderer() -> GLRenderer:
    r = GLRenderer(backend=os.environ.get("FACET_GL_BACKEND") or None)
    yield r
    r.release()


# Hypothesis: CI replays a fixed set of examples (derandomized) so a landing never depends on
# luck; locally every run explores new ones. HYPOTHESIS_PROFILE=explore runs many more.
from hypothesis import settings as _hypothesis_settings  # noqa: E402

_hypothesis_settings.register_profile("default", max_examples=40)
_hypothesis_settings.register_profile("ci", max_examples=40, derandomize=True, print_blob=True)
_hypothesis_settings.register_profile("explore", max_examples=1000)
_hypothesis_settings.load_profile("default")
if os.environ.get("HYPOTHESIS_PROFILE"):
    _hypothesis_settings.load_profile(os.environ["HYPOTHESIS_PROFILE"])
elif os.environ.get("CI"):
    _hypothesis_settings.load_profile("ci")
