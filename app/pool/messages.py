"""The messages of the render pool, typed: what the event loop submits (``Job``), what a slot sends
its worker process over the pipe (``Request`` carrying one kind of ``Work``) and what comes back
(``Reply`` carrying one kind of ``Outcome``). All are plain picklable dataclasses; a failure
crosses the pipe as ``Failed`` and becomes the one error type (``FacetError``) in the parent."""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass, field
from typing import Any, Literal

from app.common.errors import FacetError
from app.mesh import Mesh
from app.scene import Scene


@dataclass(frozen=True)
class MeshRef:
    """Which mesh a job renders: a built-in by name, or an uploaded file by its sha256."""

    hash: str
    kind: Literal["builtin", "upload"]
    name: str
    file_type: str | None = None


# -- work: one kind per job -----------------------------------------------------------------


@dataclass(frozen=True)
class RenderWork:
    """One image."""

    scene: Scene


@dataclass(frozen=True)
class SheetWork:
    """A contact sheet: one tile per scene, ``columns`` wide, ``gap`` pixels apart."""

    scenes: tuple[Scene, ...]
    columns: int
    gap: int


@dataclass(frozen=True)
class ParseWork:
    """Parse the mesh only (an upload without a render)."""


@dataclass(frozen=True)
class ProbeWork:
    """The readiness probe: a small image of a built-in that must not be blank."""

    width: int = 32
    height: int = 32


Work = RenderWork | SheetWork | ParseWork | ProbeWork


@dataclass(frozen=True)
class Request:
    """Slot -> worker: one job. ``data`` carries an upload's bytes when the worker lacks them."""

    id: int
    work: Work
    mesh: MeshRef
    data: bytes | None = None
    siblings: dict[str, bytes] | None = None  # an upload's extra files, by the names the mesh uses


# -- outcomes ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Image:
    """A rendered image file (PNG, WebP, AVIF or JPEG: ``format``) and how it was made."""

    png: bytes  # the image file, in ``format`` (PNG unless the scene asked for another)
    width: int
    height: int
    shading: str
    variant: str
    precision: str
    samples: int
    reason: str
    timings: dict[str, float]
    format: str = "png"


@dataclass(frozen=True)
class Parsed:
    """The mesh parsed (``Reply.mesh`` describes it)."""


@dataclass(frozen=True)
class Probed:
    blank: bool  # the probe image had no lit pixel


@dataclass(frozen=True)
class NeedMesh:
    """The worker evicted the upload since the slot sent it: send the bytes again."""


@dataclass(frozen=True)
class Failed:
    """No result: a user error (4xx) or a render failure (5xx). ``fault``: an unexpected exception
    in the worker, whose GL state is then not trusted (the slot replaces it)."""

    status: int
    message: str
    field: str | None = None
    fault: bool = False

    def error(self) -> FacetError:
        return FacetError(self.message, self.status, self.field)


Outcome = Image | Parsed | Probed | NeedMesh | Failed


@dataclass(frozen=True)
class MeshInfo:
    """What ``Mesh.describe`` says of the mesh a job rendered (its parts with their materials)."""

    hash: str
    name: str
    triangles: int
    vertices: int
    closed: bool
    parts: tuple[dict[str, Any], ...] = ()
    notes: tuple[str, ...] = ()

    @classmethod
    def of(cls, mesh: Mesh) -> MeshInfo:
        info = mesh.describe()
        return cls(info["hash"], info["name"], info["triangles"], info["vertices"], info["closed"],
                   tuple(info["parts"]), tuple(info["notes"]))


@dataclass
class Reply:
    """Worker -> slot. Every reply reports what the sandbox blocked and the GL objects held."""

    id: int
    outcome: Outcome
    mesh: MeshInfo | None = None
    mesh_cached: bool | None = None  # the parsed mesh was in the worker's cache
    gpu_cached: bool | None = None  # its GPU buffers were
    blocked: tuple[tuple[str, str], ...] = ()  # (audit event, detail) refused while parsing
    gl: dict[str, int] = field(default_factory=dict)
    retried: bool = False  # set by the slot: the job ran again on a fresh worker
    mesh_resent: bool = False  # set by the slot: the upload's bytes were sent twice


@dataclass(frozen=True)
class Started:
    """Worker -> slot, once: the renderer is up."""

    pid: int


@dataclass(frozen=True)
class StartFailed:
    """Worker -> slot, instead of Started: why it could not start (e.g. no GL)."""

    error: str


# -- the job of the event loop ------------------------------------------------------------------


@dataclass
class Job:
    work: Work
    mesh: MeshRef
    data: bytes | None  # an uploaded file's bytes (sent to a worker that has not seen its hash)
    future: asyncio.Future[Reply]
    loop: asyncio.AbstractEventLoop
    request_id: str | None = None  # shown in /readyz while a worker renders it
    enqueued: float = field(default_factory=time.monotonic)
    siblings: dict[str, bytes] | None = None  # its extra files (an OBJ's MTL, a glTF's buffers)

    def resolve(self, result: Reply | FacetError) -> None:
        """From any thread: hand the result to the waiting coroutine."""

        def deliver() -> None:
            if self.future.done():
                return
            if isinstance(result, FacetError):
                self.future.set_exception(result)
            else:
                self.future.set_result(result)

        self.loop.call_soon_threadsafe(deliver)


def retry_later(message: str, retry_after_s: int) -> FacetError:
    """A 503 the client may retry (Retry-After)."""
    return FacetError(message, 503, None, {"Retry-After": str(retry_after_s)})
