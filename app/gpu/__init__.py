"""Everything that touches GL: the headless context (EGL/OSMesa), compiled programs, render
targets, mesh buffers, drawing and reading back. GL objects never leave this package."""

from app.gpu.context import BACKENDS, GLContext, GLUnavailable, create_context
from app.gpu.frames import Frame, Frame8
from app.gpu.renderer import GLRenderer, WrongThread

__all__ = [
    "BACKENDS", "Frame", "Frame8", "GLContext", "GLRenderer", "GLUnavailable", "WrongThread",
    "create_context",
]
