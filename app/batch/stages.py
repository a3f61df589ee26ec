"""The worker side of batch thumbnails, shared by the local process pool and the Ray actors.

A worker owns one GLRenderer (GL context, compiled programs, uploaded meshes) for its whole life
and runs each source file through three stages on three threads, so that reading and parsing the
next file and encoding/writing the previous one overlap with rendering:

    loader thread: read bytes, sha256, parse (load_isolated: in a confined child process)
    GL thread:     plan and draw every view (app.pipeline.draw, on the thread that created the renderer)
    writer thread: pixels + PNG (app.pipeline.finish), store (write atomically, or keep the bytes for Ray)

Every failure of one file (unreadable, corrupt, over a limit, a render error) becomes a failed
Result with its reason; only the death of the process itself is left to the supervisor.
"""

from __future__ import annotations

import hashlib
import os
import queue
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

from app import pipeline
from app.batch.plan import FileJob, Thumbnail
from app.batch.remote_io import WriteBehind, adopt_storage_env, read_ahead
from app.common.confine import die_with_parent
from app.common.errors import MeshError
from app.common.files import DEFAULT_MODE, UnsafeOutput
from app.gpu import GLRenderer, GLUnavailable
from app.mesh import content_digest, mesh_from_arrays
from app.mesh.archive_folder import read_archive_entry
from app.mesh.isolate import load_isolated
from app.scene import Scene
from app.settings import MAX_TRIANGLES
from app.storage import Location
from app.storage.io import gather_source, write_output

_END = object()
# the warm-up mesh: a closed octahedron from arrays (no reader needed)
_OCTAHEDRON = (
    [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)],
    [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)],
)


@dataclass
class Result:
    """What became of one output."""

    output: Thumbnail
    status: str  # "ok" | "failed"
    reason: str | None = None
    source_sha256: str | None = None
    width: int | None = None
    height: int | None = None
    png_bytes: int | None = None
    png_sha256: str | None = None
    variant: str | None = None
    timings: dict[str, float] = field(default_factory=dict)
    data: bytes | None = None  # the image file, when the driver writes it (Ray)
    notes: tuple[str, ...] = ()  # what the loader could not honour (e.g. a missing MTL)
    format: str = "png"  # the image file's format: png, webp, avif or jpeg


def failed(job: FileJob, reason: str, source_sha256: str | None = None, **timings: float) -> list[Result]:
    return [Result(o, "failed", reason, source_sha256, timings=dict(timings)) for o in job.outputs]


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
    """The file and the siblings it names, read under the local or remote rules of
    app/storage/io.py, or a mesh of a local archive read like a folder (app/mesh/archive_folder.py);
    MeshError otherwise: the job fails, never hangs."""
    if job.entry is not None:
        found = read_archive_entry(job.source, job.root, job.entry)
        return found.data, found.siblings
    data, siblings, _warnings = gather_source(job.location, job.root, listed_size=job.listed_size)
    return data, siblings


def write_failed(result: Result, exc: BaseException) -> Result:
    """The result of an output whose write raised (app/batch/remote_io.py)."""
    return Result(result.output, "failed", _describe(exc), result.source_sha256, timings=result.timings)


def file_mode() -> int:
    return DEFAULT_MODE


def write_png(output: Thumbnail, data: bytes, mode: int | None = None) -> None:
    """Whole (app/storage/io.py): on a file system by a rename under the output folder through no
    link, 0666 less the umask, made durable by the manifest's group sync; remotely one PUT."""
    write_output(Location(output.outdir, output.options), output.rel, data,
                 file_mode() if mode is None else mode)


@dataclass
class _Loaded:
    """A job after the loader: its mesh, or the exception that stopped it."""

    job: FileJob
    digest: str | None
    mesh: Any  # Mesh | BaseException
    timings: dict[str, float]


class _Stages:
    """The three stages of one worker's run_pipeline and the queues between them."""

    def __init__(self, fetch: Callable[[FileJob], Source], renderer: GLRenderer, scenes: dict[str, Scene],
                 store: Callable[[Thumbnail, bytes], None] | None,
                 finish: Callable[[FileJob, list[Result]], None], max_triangles: int):
        self.fetch, self.renderer, self.store, self.finish = fetch, renderer, store, finish
        self.max_triangles = max_triangles
        self.by_label = {o_view.partition(":")[0]: s for o_view, s in scenes.items()}
        self.parsed: queue.Queue[Any] = queue.Queue(maxsize=1)
        self.rendered: queue.Queue[Any] = queue.Queue(maxsize=2)
        self.errors: list[BaseException] = []

    def load(self, jobs: Iterable[FileJob]) -> None:
        """Loader thread: read, hash once, parse."""
        try:
            for job, fetched in read_ahead(jobs, self.fetch):
                t0 = time.perf_counter()
                digest = None
                try:
                    data, siblings = fetched()
                    digest = content_digest(data, siblings)  # the one hash of the file (and siblings)
                    t1 = time.perf_counter()
                    mesh, _parse = load_isolated(  # in a confined child (app/mesh/isolate.py)
                        data, job.mesh_path.suffix, job.mesh_path.stem, self.max_triangles,
                        content_hash=digest, siblings=siblings)
                    timings = {"read": t1 - t0, "parse": time.perf_counter() - t1}
                    self.parsed.put(_Loaded(job, digest, mesh, timings))
                except Exception as exc:  # one bad file must not stop the batch
                    self.parsed.put(_Loaded(job, digest, exc, {"read": time.perf_counter() - t0}))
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
                self.rendered.put((item, job.outputs[0], failed(job, reason, item.digest, **item.timings)))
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
        results: list[Result] = []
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
                results.append(Result(output, "failed", reason, item.digest, timings=item.timings))
            else:
                results.append(self._encode(item, output, payload))

    def _encode(self, item: _Loaded, output: Thumbnail, drawn: pipeline.Drawn) -> Result:
        try:
            t0 = time.perf_counter()
            image = pipeline.finish(drawn)
            t1 = time.perf_counter()
            if self.store is not None:
                self.store(output, image.data)
            t2 = time.perf_counter()
        except Exception as exc:
            return Result(output, "failed", _describe(exc), item.digest, timings=item.timings)
        timings = {**item.timings, "render": drawn.seconds, "encode": t1 - t0, "write": t2 - t1}
        return Result(
            output, "ok", image.reason, item.digest, image.width, image.height, len(image.data),
            hashlib.sha256(image.data).hexdigest(), image.variant, timings,
            None if self.store is not None else image.data, item.mesh.notes, image.format,
        )


def run_pipeline(
    jobs: Iterable[FileJob],
    fetch: Callable[[FileJob], Source],
    renderer: GLRenderer,
    scenes: dict[str, Scene],
    store: Callable[[Thumbnail, bytes], None] | None,
    finish: Callable[[FileJob, list[Result]], None],
    max_triangles: int = MAX_TRIANGLES,
) -> None:
    """Process ``jobs`` in order; ``finish`` is called (on the writer thread) once per job.

    ``store`` writes one PNG (local engine); with None the bytes travel back in Result.data.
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
    storage_env: dict[str, str] | None = None,
) -> None:
    """Entry point of one pool process: messages out are ("ready", pid), ("fatal", text),
    ("done", job index, results). ``storage_env``: the parent's storage credentials and endpoints
    (app/batch/remote_io.py) now; a fork server's child would otherwise have the server's, from
    whenever it started."""
    die_with_parent()  # a killed batch leaves no orphan writing files
    if storage_env is not None:
        adopt_storage_env(storage_env)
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
    writes = WriteBehind(lambda output, png: write_png(output, png, mode),
                         lambda job, results: result_conn.send(("done", job.index, results)), write_failed)
    try:
        run_pipeline(incoming(), read_source, renderer, scenes, writes.store, writes.finish, max_triangles)
    except (BrokenPipeError, EOFError):  # the parent is gone
        pass
    finally:
        writes.close()
        renderer.release()
