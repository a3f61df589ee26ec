"""Every constant, limit and environment variable of Facet, in one place (the bottom layer: the
contract, the loaders, the GL context, the pool and the service all read it).

- Module constants: the formats read, the hard limits of the scene contract, the default limits of
  local files (CLI, batch, Python API), the PNG level.
- ``GLSettings``: the GL knobs (``FACET_GL_BACKEND``, ``FACET_LIBEGL``, ``FACET_LIBGL``,
  ``FACET_LIBOSMESA``, ``FACET_EGL_DEVICE``), read from the environment without pydantic-settings
  so that a one-shot ``facet render`` starts fast.
- ``app.settings.service.Settings`` (pydantic-settings): every knob
  read from the environment with the prefix ``FACET_`` (e.g. ``FACET_WORKERS=4``,
  ``FACET_API_TOKEN=...``), the GL ones included. The HTTP service's limits are stricter than the
  local defaults: an upload is untrusted.
"""

from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass

VERSION = "0.2.1"
RENDERER_VERSION = f"facet-{VERSION}"  # part of every ETag: a new renderer invalidates cached images
MiB = 1024 * 1024

# -- formats
MESH_FORMATS = ("stl", "obj", "ply", "off", "glb", "gltf", "3mf")  # read by the base install
CAD_FORMATS = ("step", "stp", "iges", "igs", "brep")  # B-rep files, tessellated with the facet[cad] extra
FORMATS = MESH_FORMATS + CAD_FORMATS  # mesh file types read (by extension or sniffed)
TEXT_FORMATS = ("obj", "off", "gltf")
CAD_EXTRA = "pip install 'facet[cad]'"  # what a plain install says to read STEP, IGES and BREP
FORMATS_SHOWN = "STL/OBJ/PLY/OFF/GLB/glTF/3MF, STEP/IGES/BREP with facet[cad]"  # help texts


def cad_available() -> bool:
    """Whether the ``facet[cad]`` extra (OpenCascade's ``OCP`` package) is installed: looked up,
    never imported (importing it costs seconds and ~400 MB of libraries)."""
    return importlib.util.find_spec("OCP") is not None


def unavailable_formats() -> dict[str, str]:
    """Formats listed but not readable on this install -> what to install (GET /v1/meshes)."""
    return {} if cad_available() else dict.fromkeys(CAD_FORMATS, CAD_EXTRA)

# -- the scene contract's hard limits (a request over them is invalid whatever the settings)
MAX_LIGHTS = 1024
MAX_SIDE = 8192  # pixels per image side
MAX_PIXELS = 4096 * 4096  # width * height of one image
MAX_SAMPLES = 8
MAX_EXPONENT = 1e9  # specular exponent m
MAX_SIBLINGS = 32  # extra files of one upload (an OBJ's MTLs, a glTF's buffers), multipart parts
MAX_PARTS = 4096  # parts of a mesh with their own material (and per-part overrides in a scene)

# -- bounds before work (issue 19): checked while a request is read or parsed, before it is expanded
KiB = 1024
MAX_JSON_BYTES = 512 * KiB  # default JSON body (and multipart scene/sheet part): 2x the largest legal scene
MAX_JSON_DEPTH = 32  # nesting of arrays and objects in query-string JSON (a scene needs 4)
MAX_QUERY_JSON_BYTES = 8 * KiB  # one query parameter's JSON (?scene=...); uvicorn admits 16 KiB heads
MAX_SHEET_TILES = 256  # tiles of one contact sheet whatever the settings (vary.values, variations)

# -- vertex normals: hard edges by default, the angle measured in docs/crease-angle.md
DEFAULT_CREASE_ANGLE = 43.0

# -- local files (CLI, batch, Python API): the user trusts them more than an upload
MAX_TRIANGLES = 5_000_000
BATCH_FILE_TIMEOUT_S = 300.0

# -- CAD files (app/mesh/cad.py): OpenCascade runs in a child process under these bounds
CAD_SECONDS = 60.0  # wall and CPU seconds of one tessellation (FACET_CAD_SECONDS)
CAD_MEMORY_BYTES = 4096 * MiB  # address space the child may add to the forked process (FACET_CAD_MEMORY_MIB)


def cad_bounds(environ: dict[str, str] | None = None) -> tuple[float, int]:
    """(seconds, bytes) for one CAD tessellation: the defaults above unless the environment sets
    ``FACET_CAD_SECONDS`` / ``FACET_CAD_MEMORY_MIB`` (positive numbers; anything else is an error)."""
    env = os.environ if environ is None else environ
    seconds, memory = env.get("FACET_CAD_SECONDS", "").strip(), env.get("FACET_CAD_MEMORY_MIB", "").strip()
    try:
        bounds = (float(seconds or CAD_SECONDS), int(memory) * MiB if memory else CAD_MEMORY_BYTES)
    except ValueError:
        raise ValueError("FACET_CAD_SECONDS and FACET_CAD_MEMORY_MIB must be positive numbers") from None
    if not (0 < bounds[0] < float("inf") and bounds[1] > 0):
        raise ValueError("FACET_CAD_SECONDS and FACET_CAD_MEMORY_MIB must be positive numbers")
    return bounds


# -- output
DEFAULT_COMPRESS_LEVEL = 1  # zlib level of PNGs: at large sizes encoding dominates; 1 is 2-3x faster than 6

# -- GL libraries, by soname: the unversioned links exist only where -dev packages are installed
GL_BACKENDS = ("egl", "osmesa")


GL_ENV = {
    "gl_backend": "FACET_GL_BACKEND",
    "libegl": "FACET_LIBEGL",
    "libgl": "FACET_LIBGL",
    "libosmesa": "FACET_LIBOSMESA",
    "egl_device": "FACET_EGL_DEVICE",
}


@dataclass(frozen=True)
class GLSettings:
    """Which GL backend and libraries to use (sonames); ``egl_device``: EGL device index (GPU)."""

    gl_backend: str | None = None
    libegl: str = "libEGL.so.1"
    libgl: str = "libGL.so.1"
    libosmesa: str = "libOSMesa.so.8"
    egl_device: int | None = None

    @classmethod
    def from_env(cls, environ: dict[str, str] | None = None) -> GLSettings:
        """The GL knobs from the environment (empty values are unset), checked like ``Settings``."""
        env = os.environ if environ is None else environ
        raw = {field: env.get(name, "").strip() for field, name in GL_ENV.items()}
        given = {field: value for field, value in raw.items() if value}
        backend = given.get("gl_backend", "").lower() or None
        if backend is not None and backend not in GL_BACKENDS:
            raise ValueError(f"FACET_GL_BACKEND={given['gl_backend']!r}: use one of {', '.join(GL_BACKENDS)}")
        device = given.get("egl_device")
        if device is not None and not (device.isdigit()):
            raise ValueError(f"FACET_EGL_DEVICE={device!r}: an EGL device index (0, 1, ...)")
        libraries = {key: given[key] for key in ("libegl", "libgl", "libosmesa") if key in given}
        return cls(gl_backend=backend, egl_device=None if device is None else int(device), **libraries)

