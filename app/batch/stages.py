"""The worker side of batch thumbnails, shared by the local process pool and the Ray actors.

A worker owns one GLRenderer (GL context, compiled programs, uploaded meshes) for its whole life
and runs each source file through three stages on three threads, so that reading and parsing the
next file and encoding/writing the previous one overlap with rendering:

    loader thread: read bytes, sha256, parse (load_isolated: in a confined child process)
    GL thread:     plan and draw every view (app.pipeline.draw, on the thread that created the renderer)
    writer thread: pixels + PNG (app.pipeline.finish), store (write atomically, where the worker runs)

Every failure of one file (unreadable, corrupt, over a limit, a render error) becomes a failed
record with its status and reason; only the death of the process itself is left to the supervisor.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app import pipeline
from app.batch.manifest import Record, Status
from app.batch.plan import FileJob, Thumbnail
from app.common.errors import MeshError
from app.common.files import DEFAULT_MODE, UnsafeOutput, write_atomic_under
from app.gpu import GLRenderer, GLUnavailable
from app.mesh import content_digest, gather, mesh_from_arrays
from app.mesh.isolate import load_isolated
from app.scene import Scene
from app.settings import MAX_TRIANGLES

_END = object()
# the warm-up mesh: a closed octahedron from arrays (a built-in would be a PLY, whose reader
# imports trimesh: 150 ms the first file may not need)
_OCTAHEDRON = (
    [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)],
    [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)],
)


def result(job: FileJob, output: Thumbnail, status: Status, reason: str | None = None,
           digest: str | None = None, timings: dict[str, float] | None = None, **image: Any) -> Record:
    """The manifest record of one output (the one result record: engines, runner and manifest
    share it; ``engine`` and ``time`` are set when it is written). ``timings`` in seconds."""
    return Record(source=job.source, source_sha256=digest, scene=output.scene, view=output.view,
                  output=output.rel, status=status, reason=reason,
                  timings={k: round(v, 6) for k, v in (timings or {}).items()}, **image)


def failed(job: FileJob, reason: str, source_sha256: str | None = None,
           status: Status = "render_failed", **timings: float) -> list[Record]:
    """One failed record per output of ``job``."""
    return [result(job, o, status, reason, source_sha256, timings) for o in job.outputs]


def _describe(exc: BaseException) -> str:
    if isinstance(exc, MeshError):
        return f"{exc.message} (status {exc.status})"
    if isinstance(exc, UnsafeOutput):
        return f"no output written: {exc.strerror}"
    if isinstance(exc, OSError):
        return f"cannot read the file: {exc.strerror or exc}"
    text = " ".join(str(exc).split())[:300]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


Source = tuple[bytes, dict[str, bytes]]  # a mesh file's bytes and the files beside it it names


def read_source(job: FileJob) -> Source:
    """The file and its siblings (an OBJ's MTL, a glTF's buffers: app/mesh/siblings.py), each a
    regular file within its size limit opened with ``O_NOFOLLOW | O_NONBLOCK``, whose real path
    stays inside the folder the job was found in (MeshError otherwise: the job fails, never hangs)."""
    data, siblings, _warnings = gather(job.source, job.root)  # what is left out becomes a note of the mesh
    return data, siblings


def file_mode() -> int:
    return DEFAULT_MODE


def write_png(output: Thumbnail, data: bytes, mode: int | None = None) -> None:
    """Atomically, under the output folder and through no symbolic link (UnsafeOutput otherwise,
    app/common/files.py), with the usual permissions (0666 less the umask), not yet durable: the
    manifest makes a group of PNGs durable at once before it records them (app/batch/manifest.py)."""
    write_atomic_under(output.outdir, output.rel, data, file_mode() if mode is None else mode, durable=False)


@dataclass
class _Loaded:
    """A job after the loader: its mesh, or the exception that stopped it."""

    job: FileJob
    digest: str | None
    mesh: Any  # Mesh | BaseException
    timings: dict[str, float]
    status: Status = "mesh_error"  # what a failure here is: read_failed (fetch) or mesh_error (parse)


class _Stages:
    """The three stages of one worker's run_pipeline and the queues between them."""

    def __init__(self, fetch: Callable[[FileJob], Source], renderer: GLRenderer, scenes: dict[str, Scene],
                 store: Callable[[Thumbnail, bytes], None],
                 finish: Callable[[FileJob, list[Record]], None], max_triangles: int):
        self.fetch, self.renderer, self.store, self.finish = fetch, renderer, store, finish
        self.max_triangles = max_triangles
        self.by_label = {o_view.partition(":")[0]: s for o_view, s in scenes.items()}
        self.parsed: queue.Queue[Any] = queue.Queue(maxsize=1)
        self.rendered: queue.Queue[Any] = queue.Queue(maxsize=2)
        self.errors: list[BaseException] = []

    def load(self, jobs: Iterable[FileJob]) -> None:
        """Loader thread: read, hash once, parse."""
        try:
            for job in jobs:
                t0 = time.perf_counter()
                digest: str | None = None
                stage: Status = "read_failed"
                try:
                    data, siblings = self.fetch(job)
                    stage = "mesh_error"
                    digest = content_digest(data, siblings)  # the one hash of the file (and siblings)
                    t1 = time.perf_counter()
                    mesh, _parse = load_isolated(  # in a confined child (app/mesh/isolate.py)
                        data, Path(job.source).suffix, Path(job.source).stem, self.max_triangles,
                        content_hash=digest, siblings=siblings)
                    timings = {"read": t1 - t0, "parse": time.perf_counter() - t1}
                    self.parsed.put(_Loaded(job, digest, mesh, timings))
                except Exception as exc:  # one bad file must not stop the batch
                    self.parsed.put(_Loaded(job, digest, exc, {"read": time.perf_counter() - t0}, stage))
        except BaseException as exc:  # the job source itself failed (lost connection)
            self.errors.append(exc)
        finally:
            self.parsed.put(_END)

    def draw(self) -> None:
        """GL thread (the caller's): plan and draw every view of every parsed job."""
        while not self.errors and (item := self.parsed.get()) is not _END:
            job, mesh = item.job, item.mesh
            if isinstance(mesh, BaseException):
                reason = _describe(mesh)
                failures = failed(job, reason, item.digest, item.status, **item.timings)
                self.rendered.put((item, job.outputs[0], failures))
            else:
                for output in job.outputs:
                    try:
                        drawn = pipeline.draw(self.renderer, self.by_label[output.view], mesh)
                        self.rendered.put((item, output, drawn))
                    except Exception as exc:
                        self.rendered.put((item, output, exc))
            self.rendered.put((item, None, None))

    def write(self) -> None:
        """Writer thread: pixels, PNG, store; one ``finish`` call per job."""
        results: list[Record] = []
        while (entry := self.rendered.get()) is not _END:
            item, output, payload = entry
            if output is None:  # the job is complete
                try:
                    self.finish(item.job, results)
                except BaseException as exc:  # keep draining, or the GL thread would block
                    self.errors.append(exc)
                results = []
            elif isinstance(payload, list):  # the whole job failed before rendering
                results.extend(payload)
            elif isinstance(payload, BaseException):
                reason = _describe(payload)
                results.append(result(item.job, output, "render_failed", reason, item.digest, item.timings))
            else:
                results.append(self._encode(item, output, payload))

    def _encode(self, item: _Loaded, output: Thumbnail, drawn: pipeline.Drawn) -> Record:
        status: Status = "render_failed"
        try:
            t0 = time.perf_counter()
            image = pipeline.finish(drawn)
            t1 = time.perf_counter()
            status = "write_failed"
            self.store(output, image.data)
            t2 = time.perf_counter()
        except Exception as exc:
            return result(item.job, output, status, _describe(exc), item.digest, item.timings)
        timings = {**item.timings, "render": drawn.seconds, "encode": t1 - t0, "write": t2 - t1}
        return result(
            item.job, output, "ok", image.reason, item.digest, timings, width=image.width,
            height=image.height, png_bytes=len(image.data), png_sha256=hashlib.sha256(image.data).hexdigest(),
            variant=image.variant, notes=list(item.mesh.notes), format=image.format,
        )


def run_pipeline(
    jobs: Iterable[FileJob],
    fetch: Callable[[FileJob], Source],
    renderer: GLRenderer,
    scenes: dict[str, Scene],
    store: Callable[[Thumbnail, bytes], None],
    finish: Callable[[FileJob, list[Record]], None],
    max_triangles: int = MAX_TRIANGLES,
) -> None:
    """Process ``jobs`` in order; ``finish`` is called (on the writer thread) once per job.

    ``store`` writes one PNG, where the worker runs (no image bytes travel back).
    Must be called on the thread that created ``renderer``."""
    stages = _Stages(fetch, renderer, scenes, store, finish, max_triangles)
    load_thread = threading.Thread(target=stages.load, args=(jobs,), name="facet-load", daemon=True)
    write_thread = threading.Thread(target=stages.write, name="facet-write", daemon=True)
    load_thread.start()
    write_thread.start()
    try:
        stages.draw()
    finally:
        stages.rendered.put(_END)
        write_thread.join()
        load_thread.join(timeout=5)
    if stages.errors:
        raise stages.errors[0]


# --------------------------------------------------------------------- the local worker process


def _die_with_parent() -> None:
    """Linux: get SIGKILL when the parent dies, so a killed batch leaves no orphan writing files."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


def warm_up(renderer: GLRenderer, scenes: dict[str, Scene]) -> None:
    """Compile the programs and allocate the targets of the batch's scenes on a small closed mesh
    (most thumbnail files are closed), while the parent is still planning."""
    try:
        mesh = mesh_from_arrays(*_OCTAHEDRON, name="warm-up")
        for scene in scenes.values():
            pipeline.finish(pipeline.draw(renderer, scene, mesh))
    except Exception:  # a warm-up is an optimisation: the first file shows any real trouble
        pass


def worker_main(
    job_conn: Any,
    result_conn: Any,
    scenes: dict[str, Scene],
    backend: str | None,
    max_triangles: int,
    parent_pid: int,
) -> None:
    """Entry point of one pool process: messages out are ("ready", pid), ("fatal", text),
    ("done", job index, results)."""
    _die_with_parent()
    if parent_pid and os.getppid() != parent_pid:  # the parent died before prctl took effect
        return
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    try:
        renderer = GLRenderer(backend=backend)
    except GLUnavailable as exc:
        result_conn.send(("fatal", str(exc)))
        return
    warm_up(renderer, scenes)
    result_conn.send(("ready", os.getpid()))

    def incoming() -> Iterator[FileJob]:
        while True:
            try:
                job = job_conn.recv()
            except (EOFError, OSError):
                return
            if job is None:
                return
            yield job

    mode = file_mode()

    def store(output: Thumbnail, png: bytes) -> None:
        write_png(output, png, mode)

    def finish(job: FileJob, results: list[Record]) -> None:
        result_conn.send(("done", job.index, results))

    try:
        run_pipeline(incoming(), read_source, renderer, scenes, store, finish, max_triangles)
    except (BrokenPipeError, EOFError):  # the parent is gone
        pass
    finally:
        renderer.release()
