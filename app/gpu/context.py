"""Creating the headless OpenGL context: EGL first, OSMesa as the fallback.

Everything is read through ``app.settings.GLSettings`` (the environment):
``FACET_GL_BACKEND=egl|osmesa`` forces one backend, ``FACET_LIBEGL``/``FACET_LIBGL``/
``FACET_LIBOSMESA`` name the libraries (by soname,
``libEGL.so.1``, ``libGL.so.1``, ``libOSMesa.so.8``, because the unversioned links exist only
where -dev packages are installed), ``FACET_EGL_DEVICE`` picks an EGL device (GPU); without it, a
process given a GPU (``CUDA_VISIBLE_DEVICES``, as Ray sets it) uses the EGL device that is that
CUDA device (app/gpu/egl_devices.py). Every context
needs OpenGL 4.3 core (storage buffers). A context belongs to the thread that created it; Facet
gives each render worker its own.

One moderngl internal is relied on: ``moderngl._store.default_context`` (moderngl keeps the
context made by ``init_context`` as a process-wide default; Facet owns its contexts explicitly and
clears it). It is checked, not assumed: without it nothing is cleared (harmless: the default is
then merely kept alive) and ``internals_report()`` says so.
"""

from __future__ import annotations

import ctypes
import threading
from dataclasses import dataclass
from typing import Any

import moderngl

from app.gpu.egl_devices import cuda_egl_device
from app.settings import GL_BACKENDS, GLSettings

GL_REQUIRE = 430
BACKENDS = GL_BACKENDS

# OSMesa constants (GL/osmesa.h)
_OSMESA_FORMAT = 0x22
_OSMESA_DEPTH_BITS = 0x30
_OSMESA_STENCIL_BITS = 0x31
_OSMESA_ACCUM_BITS = 0x32
_OSMESA_PROFILE = 0x33
_OSMESA_CORE_PROFILE = 0x34
_OSMESA_CONTEXT_MAJOR_VERSION = 0x36
_OSMESA_CONTEXT_MINOR_VERSION = 0x37
_GL_RGBA = 0x1908
_GL_UNSIGNED_BYTE = 0x1401


class GLUnavailable(RuntimeError):
    """No headless OpenGL context could be created; the message names what is missing."""


_FINISH = ctypes.CFUNCTYPE(None)  # void glFinish(void); ctypes releases the GIL for the call
_current = threading.local()  # the GLContext last made current on this thread
_created = 0  # contexts created in this process (a fork of it would inherit a half-copied driver)


def gl_was_used() -> bool:
    """Whether this process ever created a GL context: then it must not fork workers that use GL
    (the driver's threads are not copied; llvmpipe's children hang), only spawn them."""
    return _created > 0


@dataclass(eq=False)
class GLContext:
    """A moderngl context plus what made it. Keep ``keepalive`` referenced for OSMesa."""

    ctx: moderngl.Context
    backend: str
    keepalive: Any = None
    finish_entry: int = 0  # the driver's glFinish, to wait with the GIL released (0: moderngl's)

    def __post_init__(self) -> None:
        global _created
        _created += 1
        _current.context = self  # creating a context makes it current
        self._finish = _FINISH(self.finish_entry) if self.finish_entry else None

    def wait(self) -> None:
        """Wait until the GL has finished all work, without holding Python's GIL (moderngl's own
        calls hold it: a batch worker's loader and writer threads would stop while the driver
        rasterises)."""
        if self._finish is not None:
            self._finish()
        else:
            self.ctx.finish()

    def make_current(self) -> None:
        """Make this context current on the calling thread (cheap when it already is)."""
        if getattr(_current, "context", None) is not self:
            self.ctx.__enter__()
            _current.context = self

    def info(self) -> dict[str, Any]:
        """Backend, renderer, version and the limits Facet depends on."""
        info = self.ctx.info
        return {
            "backend": self.backend,
            "vendor": info.get("GL_VENDOR"),
            "renderer": info.get("GL_RENDERER"),
            "version": info.get("GL_VERSION"),
            "max_samples": self.ctx.max_samples,
            "max_texture_size": info.get("GL_MAX_TEXTURE_SIZE"),
            "max_renderbuffer_size": info.get("GL_MAX_RENDERBUFFER_SIZE"),
            "max_viewport_dims": info.get("GL_MAX_VIEWPORT_DIMS"),
            "max_shader_storage_block_size": info.get("GL_MAX_SHADER_STORAGE_BLOCK_SIZE"),
        }


def _egl(settings: GLSettings, device: int | None) -> GLContext:
    try:
        ctypes.CDLL(settings.libegl)
    except OSError as exc:
        raise GLUnavailable(
            f"EGL: cannot load {settings.libegl} (apt-get install libegl1 libegl-mesa0)"
        ) from exc
    kwargs: dict[str, Any] = {"backend": "egl", "libegl": settings.libegl, "libgl": settings.libgl}
    if device is None:  # the device choice: the GPU this process was given (app/gpu/egl_devices.py)
        device = cuda_egl_device(settings.libegl)
    if device is not None:
        kwargs["device_index"] = device
    try:
        ctx = moderngl.create_standalone_context(require=GL_REQUIRE, **kwargs)
    except Exception as exc:  # glcontext raises plain Exception
        raise GLUnavailable(
            f"EGL: no OpenGL {GL_REQUIRE // 100}.{GL_REQUIRE % 100 // 10} context ({exc})"
        ) from exc
    return GLContext(ctx, "egl", finish_entry=_egl_entry(settings.libegl, b"glFinish"))


def _egl_entry(libegl: str, name: bytes) -> int:
    """A GL entry point of the current EGL context's driver (0 when EGL does not give it)."""
    try:
        get = ctypes.CDLL(libegl).eglGetProcAddress
    except (OSError, AttributeError):
        return 0
    get.restype = ctypes.c_void_p
    get.argtypes = [ctypes.c_char_p]
    return int(get(name) or 0)


class _OSMesaLoader:
    """The loader moderngl.init_context asks for GL entry points."""

    handle: _OSMesaHandle | None = None

    def __init__(self, lib: ctypes.CDLL):
        self._make_current = lib.OSMesaMakeCurrent
        self._get = lib.OSMesaGetProcAddress
        self._get.restype = ctypes.c_void_p
        self._get.argtypes = [ctypes.c_char_p]

    def load_opengl_function(self, name: str) -> int:
        return self._get(name.encode()) or 0

    def __enter__(self) -> None:  # moderngl calls this from Context.__enter__
        handle = self.handle
        if handle is not None:
            self._make_current(handle.context, handle.buffer, _GL_UNSIGNED_BYTE, 4, 4)

    def __exit__(self, *args: object) -> None:
        pass

    def release(self) -> None:  # moderngl calls this when the context is released
        pass


@dataclass
class _OSMesaHandle:
    lib: ctypes.CDLL
    context: int
    buffer: Any

    def __del__(self) -> None:
        try:
            self.lib.OSMesaDestroyContext(ctypes.c_void_p(self.context))
        except Exception:
            pass


def _osmesa(settings: GLSettings, device: int | None) -> GLContext:
    try:
        lib = ctypes.CDLL(settings.libosmesa)
    except OSError as exc:
        raise GLUnavailable(f"OSMesa: cannot load {settings.libosmesa} (apt-get install libosmesa6)") from exc
    lib.OSMesaCreateContextAttribs.restype = ctypes.c_void_p
    lib.OSMesaCreateContextAttribs.argtypes = [ctypes.POINTER(ctypes.c_int), ctypes.c_void_p]
    lib.OSMesaMakeCurrent.restype = ctypes.c_ubyte
    lib.OSMesaMakeCurrent.argtypes = [
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_uint,
        ctypes.c_int,
        ctypes.c_int,
    ]
    lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
    attribs = [
        _OSMESA_FORMAT, _GL_RGBA,
        _OSMESA_DEPTH_BITS, 24,
        _OSMESA_STENCIL_BITS, 0,
        _OSMESA_ACCUM_BITS, 0,
        _OSMESA_PROFILE, _OSMESA_CORE_PROFILE,
        _OSMESA_CONTEXT_MAJOR_VERSION, GL_REQUIRE // 100,
        _OSMESA_CONTEXT_MINOR_VERSION, GL_REQUIRE % 100 // 10,
        0,
    ]  # fmt: skip
    handle = lib.OSMesaCreateContextAttribs((ctypes.c_int * len(attribs))(*attribs), None)
    if not handle:
        raise GLUnavailable(f"OSMesa: OSMesaCreateContextAttribs failed for OpenGL {GL_REQUIRE} core")
    buffer = (ctypes.c_ubyte * (4 * 4 * 4))()  # rendering goes to framebuffer objects
    if not lib.OSMesaMakeCurrent(handle, buffer, _GL_UNSIGNED_BYTE, 4, 4):
        lib.OSMesaDestroyContext(handle)
        raise GLUnavailable("OSMesa: OSMesaMakeCurrent failed")
    keep = _OSMesaHandle(lib, handle, buffer)
    loader = _OSMesaLoader(lib)
    loader.handle = keep
    try:
        moderngl.init_context(loader)
        ctx = moderngl.get_context()
    except Exception as exc:
        raise GLUnavailable(f"OSMesa: moderngl could not use the context ({exc})") from exc
    _forget_default_context()
    if ctx.version_code < GL_REQUIRE:
        raise GLUnavailable(f"OSMesa: OpenGL {ctx.version_code} < {GL_REQUIRE}")
    return GLContext(ctx, "osmesa", keep, finish_entry=loader.load_opengl_function("glFinish"))


def _forget_default_context() -> None:
    """moderngl keeps the context of ``init_context`` as a process-wide default; Facet owns this one."""
    store = getattr(moderngl, "_store", None)
    if store is not None and hasattr(store, "default_context"):
        store.default_context = None


def internals_report() -> list[str]:
    """The moderngl internals this module relies on that the installed moderngl lacks."""
    store = getattr(moderngl, "_store", None)
    if store is not None and hasattr(store, "default_context"):
        return []
    return ["moderngl._store.default_context"]


_FACTORIES = {"egl": _egl, "osmesa": _osmesa}


def create_context(
    backend: str | None = None, settings: GLSettings | None = None, egl_device: int | None = None
) -> GLContext:
    """A new headless context: ``backend``, else the settings' (FACET_GL_BACKEND), else EGL then
    OSMesa. ``egl_device``: an EGL device index (default: FACET_EGL_DEVICE, else the default)."""
    if settings is None:
        try:
            settings = GLSettings.from_env()
        except ValueError as exc:  # e.g. FACET_GL_BACKEND=vulkan
            raise GLUnavailable(str(exc)) from None
    wanted = backend or settings.gl_backend
    device = egl_device if egl_device is not None else settings.egl_device
    if wanted is not None:
        if wanted not in _FACTORIES:
            raise GLUnavailable(f"FACET_GL_BACKEND must be one of {', '.join(BACKENDS)}, not {wanted!r}")
        return _FACTORIES[wanted](settings, device)
    errors = []
    for name in BACKENDS:
        try:
            return _FACTORIES[name](settings, device)
        except GLUnavailable as exc:
            errors.append(str(exc))
    raise GLUnavailable("no headless OpenGL: " + "; ".join(errors))
