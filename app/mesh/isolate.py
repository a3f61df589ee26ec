"""Parse untrusted bytes in a short-lived child process that is confined before it reads them.

``load_isolated`` forks the caller; the child closes every descriptor but its result pipe, asks
for SIGKILL when its parent dies, confines itself (app/common/confine.py: no_new_privs; Landlock:
read-only beneath the interpreter's, the packages' and the shared libraries' folders, no TCP;
seccomp: no sockets, exec, namespaces, writes), parses under the audit hook (app/mesh/sandbox.py,
the second line) and sends the Mesh back through the pipe. The parent believes nothing it
receives: the reply is unpickled with an allow-list of classes and the Mesh is rebuilt from checked
arrays (app/mesh/checked.py), so a parser that was taken over can hand back a wrong picture but
neither code nor an index outside its arrays.

The confinement is the child's alone (none of it can be undone), so the caller's GL context, pipes
and environment are untouched; the child inherits the caller's RLIMIT_AS. A parser that crashes
or runs out of memory costs the child, not the caller: a MeshError (422, 413).
"""

from __future__ import annotations

import functools
import io
import logging
import os
import pickle
import signal
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from app.common import confine
from app.common.errors import FacetError, MeshError
from app.mesh import sandbox
from app.mesh.checked import checked_mesh, numpy_globals
from app.mesh.load import load_mesh
from app.mesh.model import Mesh, mesh_from_arrays
from app.mesh.samples import sample_bytes
from app.settings import FORMATS, MAX_TRIANGLES

log = logging.getLogger("facet.sandbox")
SHARED_LIBRARIES = ("/usr/lib", "/lib", "/usr/lib64", "/lib64", "/usr/local/lib", "/etc/ld.so.cache")
_TRUSTED_CLASSES = frozenset({
    ("app.mesh.model", "Mesh"), ("app.mesh.materials", "MeshMaterials"), ("app.mesh.parsed", "FileMaterial"),
    ("app.mesh.texture", "Texture"), ("app.mesh.texture", "Sampler"),
})
OUT_OF_MEMORY = "the mesh needs more memory than a worker may use"
_reported: set[str] = set()  # each missing layer is logged once per process


class ParseFailed(MeshError):
    """A MeshError from an isolated parse, with what the parse did (``parse``)."""

    parse: Parse | None = None


@dataclass
class Parse:
    """What one isolated parse did: the confinement layers applied and those missing (with the
    kernel's reason), and what the audit hook refused (event, detail)."""

    applied: list[str] = field(default_factory=list)
    missing: dict[str, str] = field(default_factory=dict)
    blocked: list[tuple[str, str]] = field(default_factory=list)


def read_roots() -> tuple[str, ...]:
    """What a confined parser may read: the audit hook's code roots and the shared libraries."""
    return tuple(root.rstrip(os.sep) or os.sep for root in sandbox.code_roots()) + SHARED_LIBRARIES


def _outcome(work: Callable[[], Mesh]) -> tuple[str, Any]:
    try:
        return "ok", work()
    except FacetError as exc:
        return "error", (exc.message, exc.status, exc.field)
    except MemoryError:
        return "error", (OUT_OF_MEMORY, 413, None)
    except Exception as exc:  # a parser's own failure on bad bytes
        return "error", (f"the mesh could not be parsed: {type(exc).__name__}", 422, None)


def _encoded(reply: tuple[Any, ...]) -> bytes:
    try:
        return pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
    except MemoryError:  # the mesh fitted, its copy for the pipe does not
        return pickle.dumps(("error", (OUT_OF_MEMORY, 413, None), *reply[2:]))


def _child(write_fd: int, parent: int, work: Callable[[], Mesh]) -> None:
    """The forked child: confine, parse, send (kind, payload, applied, missing, blocked); exit
    without running the caller's cleanup."""
    status = 1
    try:
        confine.die_with_parent()
        if os.getppid() == parent:
            os.closerange(3, write_fd)
            os.closerange(write_fd + 1, os.sysconf("SC_OPEN_MAX"))
            done = confine.confine(read_roots())
            with sandbox.guard() as guard:
                kind, payload = _outcome(work)
            view = memoryview(_encoded((kind, payload, done.applied, done.missing, guard.violations)))
            while view:
                view = view[os.write(write_fd, view):]
            status = 0
    finally:  # nothing may unwind into the caller's code in a forked copy
        os._exit(status)


class _AllowList(pickle.Unpickler):
    """Only the classes of a Mesh and numpy's plain-array reconstruction may be named."""

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _TRUSTED_CLASSES or (module, name) in numpy_globals():
            return super().find_class(module, name)
        raise pickle.UnpicklingError(f"{module}.{name} is not allowed from a parser")


def _read_all(read_fd: int) -> bytes:
    chunks = []
    while chunk := os.read(read_fd, 1 << 20):
        chunks.append(chunk)
    return b"".join(chunks)


def _event_name(event: object) -> str:
    """A refused event's name from the child, one of the audit hook's (a metric label)."""
    return event if isinstance(event, str) and event in sandbox.EVENTS else "other"


def _decode(data: bytes) -> tuple[str, Any, Parse]:
    try:
        kind, payload, applied, missing, blocked = _AllowList(io.BytesIO(data)).load()
        report = Parse(
            [str(a) for a in applied], {str(k): str(v) for k, v in dict(missing).items()},
            [(_event_name(event), str(detail)[:200]) for event, detail in blocked],
        )
    except (pickle.UnpicklingError, TypeError, ValueError, AttributeError, EOFError, ImportError) as exc:
        log.error("a parser sent back something that is not a reply: %s", exc)
        raise MeshError("the mesh parser returned no usable mesh") from None
    for layer, reason in report.missing.items():
        if layer not in _reported:
            _reported.add(layer)
            log.warning("parser confinement: %s is not available here (%s); see SECURITY.md", layer, reason)
    return str(kind), payload, report


def _died(wait_status: int) -> MeshError:
    code = os.waitstatus_to_exitcode(wait_status)
    how = signal.Signals(-code).name if -code in {s.value for s in signal.Signals} else f"status {code}"
    return MeshError(f"the mesh parser died ({how}); the file cannot be read", 422)


@functools.cache
def preload_readers() -> None:
    """Load every format's sample file here, once per process, before the first fork. A fork copies
    only the forking thread: a module another thread was importing at that moment stays locked in
    the child for ever (CPython's per-module import locks), so the child must find every module a
    parse needs already imported (seen: a batch worker's child stuck importing trimesh's PLY
    reader while another thread of the worker imported numpy.lib.recfunctions)."""
    for kind in FORMATS:
        try:
            data, siblings = sample_bytes(kind)
            load_mesh(data, kind, f"sample.{kind}", siblings=siblings)
        except (FacetError, OSError) as exc:  # a sample that does not load leaves its reader cold
            log.warning("preloading the %s reader failed: %s", kind, exc)


def run_isolated(work: Callable[[], Mesh], max_triangles: int = MAX_TRIANGLES) -> tuple[Mesh, Parse]:
    """Run ``work`` (a parse) in a confined child: its Mesh (checked) and what the child did; its
    FacetError is raised here as a ParseFailed. A child that dies without answering is a MeshError."""
    preload_readers()
    read_fd, write_fd = os.pipe()
    parent = os.getpid()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child ends in os._exit
        os.close(read_fd)
        _child(write_fd, parent, work)
    os.close(write_fd)
    try:
        data = _read_all(read_fd)
    finally:
        os.close(read_fd)
        _, wait_status = os.waitpid(pid, 0)
    if not data:
        raise _died(wait_status)
    kind, payload, report = _decode(data)
    if kind != "ok":
        message, status, at = payload
        error = ParseFailed(str(message), int(status), None if at is None else str(at))
        error.parse = report
        raise error
    return checked_mesh(payload, max_triangles), report


@functools.cache
def probe() -> Parse:
    """What confinement this machine gives a parser (one isolated parse of a tetrahedron, once per
    process): for /readyz and /metrics."""
    tetra = ([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)])
    try:
        return run_isolated(lambda: mesh_from_arrays(*tetra, name="probe"))[1]
    except (MeshError, OSError) as exc:
        return Parse([], {"all": f"the isolated parse failed: {exc}"})


def load_isolated(
    data: bytes, file_type: str | None = None, name: str | None = None,
    max_triangles: int = MAX_TRIANGLES, **options: Any,
) -> tuple[Mesh, Parse]:
    """``load_mesh(data, ...)`` in a confined child: the one way untrusted bytes are parsed (the
    render worker and the batch loader call it)."""
    return run_isolated(lambda: load_mesh(data, file_type, name, max_triangles, **options), max_triangles)
