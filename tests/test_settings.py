"""The GL knobs read without pydantic-settings agree with ``Settings``; bad values are named."""

from __future__ import annotations

import subprocess
import sys

import pytest

from app.gpu.context import GLUnavailable, create_context
from app.settings import GL_ENV, GLSettings
from app.settings.service import Settings


def test_gl_defaults_match_the_service_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in GL_ENV.values():  # make test sets FACET_GL_BACKEND
        monkeypatch.delenv(name, raising=False)
    service = Settings()
    assert service.gl() == GLSettings.from_env({})
    for field in GL_ENV:
        assert getattr(GLSettings(), field) == getattr(service, field)


def test_gl_values_are_read_like_the_service_settings(monkeypatch: pytest.MonkeyPatch) -> None:
    environ = {
        "FACET_GL_BACKEND": "osmesa",
        "FACET_LIBEGL": "libEGL.so.9",
        "FACET_LIBGL": "libGL.so.9",
        "FACET_LIBOSMESA": "libOSMesa.so.9",
        "FACET_EGL_DEVICE": "2",
    }
    for name, value in environ.items():
        monkeypatch.setenv(name, value)
    light = GLSettings.from_env()
    assert light == Settings().gl()
    assert light == GLSettings("osmesa", "libEGL.so.9", "libGL.so.9", "libOSMesa.so.9", 2)


def test_empty_gl_values_are_unset() -> None:
    assert GLSettings.from_env({"FACET_GL_BACKEND": " ", "FACET_EGL_DEVICE": ""}) == GLSettings()


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [("FACET_GL_BACKEND", "vulkan", "egl, osmesa"), ("FACET_EGL_DEVICE", "first", "device index")],
)
def test_bad_gl_values_are_named(name: str, value: str, message: str) -> None:
    with pytest.raises(ValueError, match=message) as caught:
        GLSettings.from_env({name: value})
    assert name in str(caught.value)


def test_a_bad_backend_is_a_gl_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FACET_GL_BACKEND", "vulkan")
    with pytest.raises(GLUnavailable, match="FACET_GL_BACKEND='vulkan'"):
        create_context()


def test_the_cli_does_not_import_pydantic_settings() -> None:
    """A one-shot render starts without the service's settings machinery (~60 ms)."""
    code = "import sys, app.cli.main, app.pipeline, app.gpu; print('pydantic_settings' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
