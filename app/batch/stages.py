"""The worker side of batch thumbnails, shared by the local process pool and the Ray actors.

A worker owns one Renderer (GL context, compiled programs, uploaded meshes) for its whole life
and runs each source file through three stages on three threads, so that reading and parsing the
next file and encoding/writing the previous one overlap with rendering:

    loader thread: read bytes, sha256, parse (load_mesh)
    GL thread:     choose shading, render every view (the thread that created the Renderer)
    writer thread: tone map + PNG encode, store (write atomically, or keep the bytes for Ray)

Every failure of one file (unreadable, corrupt, over a limit, a render error) becomes a failed
Result with its reason; only the death of the process itself is left to the supervisor.
"""

from __future__ import annotations

import hashlib
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.batch.plan import Job, Output
from app.scene.contract import Scene

DEFAULT_MAX_TRIANGLES = 5_000_000
_END = object()


@dataclass
class Result:
    """What became of one output."""

    output: Output
    status: str  # "ok" | "failed"
    reason: str | None = None
    source_sha256: str | None = None
    width: int | None = None
    height: int | None = None
    png_bytes: int | None = None
    png_sha256: str | None = None
    variant: str | None = None
    timings: dict[str, float] = field(default_factory=dict)
    data: bytes | None = None  # the PNG, when the driver writes it (Ray)


def failed(job: Job, reason: str, source_sha256: str | None = None, **timings: float) -> list[Result]:
    return [Result(o, "failed", reason, source_sha256, timings=dict(timings)) for o in job.outputs]


def _describe(exc: BaseException) -> str:
    from app.mesh.load import MeshError

    if isinstance(exc, MeshError):
        return f"{exc.message} (status {exc.status})"
    if isinstance(exc, OSError):
        return f"cannot read the file: {exc.strerror or exc}"
    text = " ".join(str(exc).split())[:300]
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def read_file(job: Job) -> bytes:
    return Path(job.source).read_bytes()


def file_mode() -> int:
    from app.common.files import DEFAULT_MODE

    return DEFAULT_MODE


def write_png(path: str, data: bytes, mode: int | None = None) -> None:
    """Atomically, with the usual permissions (0666 less the umask)."""
    from app.common.files import write_atomic

    write_atomic(path, data, file_mode() if mode is None else mode)


def run_pipeline(
    jobs: Iterable[Job],
    fetch: Callable[[Job], bytes],
    renderer: Any,
    scenes: dict[str, Scene],
    store: Callable[[Output, bytes], None] | None,
    finish: Callable[[Job, list[Result]], None],
    max_triangles: int = DEFAULT_MAX_TRIANGLES,
) -> None:
    """Process ``jobs`` in order; ``finish`` is called (on the writer thread) once per job.

    ``store`` writes one PNG (local engine); with None the bytes travel back in Result.data.
    Must be called on the thread that created ``renderer``."""
    from app.mesh.load import load_mesh
    from app.pipeline import encode_frame, render_frame
    from app.plan.auto import choose_shading

    by_label = {o_view.partition(":")[0]: s for o_view, s in scenes.items()}
    parsed: queue.Queue[Any] = queue.Queue(maxsize=1)
    rendered: queue.Queue[Any] = queue.Queue(maxsize=2)
    errors: list[BaseException] = []

    def loader() -> None:
        try:
            for job in jobs:
                t0 = time.perf_counter()
                digest = None
                try:
                    data = fetch(job)
                    digest = hashlib.sha256(data).hexdigest()
                    t1 = time.perf_counter()
                    mesh = load_mesh(data, file_type=Path(job.source).suffix, name=Path(job.source).stem,
                                     max_triangles=max_triangles)
                    t2 = time.perf_counter()
                    parsed.put((job, digest, mesh, {"read": t1 - t0, "parse": t2 - t1}))
                except Exception as exc:  # one bad file must not stop the batch
                    parsed.put((job, digest, exc, {"read": time.perf_counter() - t0}))
        except BaseException as exc:  # the job source itself failed (lost connection)
            errors.append(exc)
        finally:
            parsed.put(_END)

    def writer() -> None:
        results: list[Result] = []
        while (item := rendered.get()) is not _END:
            job, output, payload, common = item
            if output is None:  # the job is complete
                try:
                    finish(job, results)
                except BaseException as exc:  # keep draining, or the GL thread would block
                    errors.append(exc)
                results = []
                continue
            if isinstance(payload, list):  # the whole job failed before rendering
                results.extend(payload)
                continue
            if isinstance(payload, BaseException):
                reason = _describe(payload)
                results.append(Result(output, "failed", reason, common["sha"], timings=common["t"]))
                continue
            frame, reason, render_time = payload
            try:
                t0 = time.perf_counter()
                png = encode_frame(frame, by_label[output.view])
                t1 = time.perf_counter()
                if store is not None:
                    store(output, png)
                t2 = time.perf_counter()
                timings = {**common["t"], "render": render_time, "encode": t1 - t0, "write": t2 - t1}
                results.append(Result(
                    output, "ok", reason, common["sha"], frame.width, frame.height, len(png),
                    hashlib.sha256(png).hexdigest(), frame.variant.label(), timings,
                    None if store is not None else png,
                ))
            except Exception as exc:
                results.append(Result(output, "failed", _describe(exc), common["sha"], timings=common["t"]))

    load_thread = threading.Thread(target=loader, name="facet-load", daemon=True)
    write_thread = threading.Thread(target=writer, name="facet-write", daemon=True)
    load_thread.start()
    write_thread.start()
    try:
        while not errors and (item := parsed.get()) is not _END:
            job, digest, mesh, timings = item
            common = {"sha": digest, "t": timings}
            if isinstance(mesh, BaseException):
                rendered.put((job, job.outputs[0], failed(job, _describe(mesh), digest, **timings), common))
            else:
                for output in job.outputs:
                    scene = by_label[output.view]
                    t0 = time.perf_counter()
                    try:
                        shading, reason = choose_shading(scene, mesh)
                        frame = render_frame(renderer, scene, mesh, shading)
                        rendered.put((job, output, (frame, reason, time.perf_counter() - t0), common))
                    except Exception as exc:
                        rendered.put((job, output, exc, common))
            rendered.put((job, None, None, common))
    finally:
        rendered.put(_END)
        write_thread.join()
        load_thread.join(timeout=5)
    if errors:
        raise errors[0]


# --------------------------------------------------------------------- the local worker process


def _die_with_parent() -> None:
    """Linux: get SIGKILL when the parent dies, so a killed batch leaves no orphan writing files."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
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
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        return
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    from app.gpu.context import GLUnavailable
    from app.gpu.renderer import Renderer

    try:
        renderer = Renderer(backend=backend)
    except GLUnavailable as exc:
        result_conn.send(("fatal", str(exc)))
        return
    result_conn.send(("ready", os.getpid()))

    def incoming() -> Iterator[Job]:
        while True:
            try:
                job = job_conn.recv()
            except (EOFError, OSError):
                return
            if job is None:
                return
            yield job

    mode = file_mode()

    def store(output: Output, png: bytes) -> None:
        write_png(output.path, png, mode)

    def finish(job: Job, results: list[Result]) -> None:
        result_conn.send(("done", job.index, results))

    try:
        run_pipeline(incoming(), read_file, renderer, scenes, store, finish, max_triangles)
    except (BrokenPipeError, EOFError):  # the parent is gone
        pass
    finally:
        renderer.release()
