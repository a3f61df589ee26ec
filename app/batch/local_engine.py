"""The local engine: N worker processes, each owning a GLRenderer for its whole life, fed a few
jobs ahead over a pipe and supervised by the parent, which only schedules.

Workers are forked (on Linux; spawned elsewhere) from the parent, which has imported everything
a worker runs and holds no GL context and no other thread at that point: a worker is up in
milliseconds instead of re-importing numpy, moderngl and Facet. A process that has made a GL
context (a notebook with a Renderer, the tests) starts them from a fork server instead. They
are started before the parent plans the batch (walks the folders, hashes the sources, reads the
manifest), and each compiles its first programs while the parent plans.

Supervision: a worker that dies (native crash, OOM kill) or stays silent past the timeout is
replaced. If it held one job, that file is recorded as failed with the reason; if it held
several (it works on a few at once), they are retried one at a time on a fresh worker, so only
the file that really kills a worker is recorded as failed.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections import deque
from collections.abc import Callable
from multiprocessing.connection import wait
from typing import Any

from app.batch.manifest import Record, Status
from app.batch.plan import FileJob
from app.batch.stages import failed, worker_main
from app.common.supervision import MAX_STARTUP_DEATHS, STARTUP_TIMEOUT_S, death_reason
from app.gpu import GLUnavailable
from app.gpu.context import gl_was_used
from app.scene import Scene
from app.settings import BATCH_FILE_TIMEOUT_S, MAX_TRIANGLES

JOBS_AHEAD = 3  # jobs in flight per worker: one parsing, one rendering, one encoding
OnResult = Callable[[FileJob, list[Record]], None]


class _Worker:
    def __init__(self, ctx: Any, args: tuple[Any, ...]):
        job_read, self.jobs = ctx.Pipe(duplex=False)
        self.results, result_write = ctx.Pipe(duplex=False)
        # a fork server's child has the server as its parent, which outlives us only briefly
        parent = 0 if ctx.get_start_method() == "forkserver" else os.getpid()
        self.process = ctx.Process(target=worker_main, args=(job_read, result_write, *args, parent),
                                   name="facet-thumbs-worker", daemon=True)
        self.process.start()
        job_read.close()  # the child has its own copies; closing ours makes its death an EOF
        result_write.close()
        self.outstanding: list[FileJob] = []
        self.isolated = False  # working on one suspect job alone
        self.ready = False
        self.last_activity = time.monotonic()

    def give(self, job: FileJob) -> None:
        if not self.outstanding and self.ready:
            self.last_activity = time.monotonic()
        self.outstanding.append(job)
        self.jobs.send(job)

    def stop(self, timeout: float = 10.0) -> None:
        """Ask it to finish what it holds and exit (timeout 0: kill it now)."""
        try:
            if timeout > 0:
                self.jobs.send(None)
        except OSError:
            pass
        self.process.join(timeout)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.jobs.close()
        self.results.close()


def start_method() -> str:
    """fork where it is safe (Linux, and no GL context ever made in this process), else a fork
    server (one fresh process that imports the worker's modules, then forks), else spawn."""
    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and not gl_was_used():
        return "fork"
    return "forkserver" if "forkserver" in methods else "spawn"


class LocalEngine:
    """The parent's side: start the workers (``LocalEngine(...)``), then ``run(jobs, on_result)``
    feeds them, collects results and replaces the dead and the silent; ``stop()`` ends them."""

    def __init__(self, scenes: dict[str, Scene], workers: int = 1, backend: str | None = None,
                 max_triangles: int = MAX_TRIANGLES, timeout: float = BATCH_FILE_TIMEOUT_S):
        self.ctx: Any = multiprocessing.get_context(start_method())
        if self.ctx.get_start_method() == "forkserver":
            self.ctx.set_forkserver_preload([worker_main.__module__])
        self.args = (scenes, backend, max_triangles)
        self.timeout = timeout
        self.on_result: OnResult = lambda job, results: None
        self.pending: deque[FileJob] = deque()
        self.suspects: deque[FileJob] = deque()
        self.pool = [_Worker(self.ctx, self.args) for _ in range(max(1, workers))]
        self.startup_deaths = 0

    def run(self, jobs: list[FileJob], on_result: OnResult) -> None:
        """Render ``jobs``; ``on_result`` is called once per job, in completion order."""
        self.on_result = on_result
        self.pending.extend(jobs)
        surplus = self.pool[max(1, len(jobs)):]  # fewer files than workers: the rest stop now
        for worker in surplus:
            worker.stop(timeout=0)
            self.pool.remove(worker)
        try:
            while self.busy():
                self.feed()
                self.collect()
                self.check_deadlines()
        except BaseException:  # Ctrl-C, or no GL: what the workers hold would go unrecorded anyway
            self.stop(timeout=0)
            raise

    def busy(self) -> bool:
        return bool(self.pending or self.suspects or any(w.outstanding for w in self.pool))

    def replace(self, worker: _Worker, reason: str, status: Status = "render_failed") -> None:
        held = worker.outstanding
        if not worker.ready:  # it died starting up: not the fault of the files it was given
            (self.suspects if worker.isolated else self.pending).extendleft(reversed(held))
        elif held and (worker.isolated or len(held) == 1):
            self.on_result(held[0], failed(held[0], reason, status=status))
            self.suspects.extend(held[1:])
        else:
            self.suspects.extend(held)
        self.startup_deaths = 0 if worker.ready else self.startup_deaths + 1
        if self.startup_deaths >= MAX_STARTUP_DEATHS:
            raise GLUnavailable(f"render workers die while starting: {reason}")
        worker.outstanding = []
        worker.stop(timeout=1.0)
        self.pool[self.pool.index(worker)] = _Worker(self.ctx, self.args)

    def feed(self) -> None:
        for w in self.pool:
            if not w.outstanding and self.suspects:
                w.isolated = True
                w.give(self.suspects.popleft())
            elif not w.isolated:
                while self.pending and len(w.outstanding) < JOBS_AHEAD:
                    w.give(self.pending.popleft())

    def collect(self) -> None:
        """Wait up to a second for results or deaths; handle them."""
        by_conn = {w.results: w for w in self.pool}
        by_sentinel = {w.process.sentinel: w for w in self.pool}
        dead: list[_Worker] = []
        for item in wait([*by_conn, *by_sentinel], timeout=1.0):
            worker = by_conn.get(item)  # type: ignore[call-overload]
            if worker is None:
                dead.append(by_sentinel[item])  # type: ignore[index]
                continue
            try:
                while worker.results.poll():
                    _handle(worker, worker.results.recv(), self.on_result)
            except (EOFError, OSError):
                dead.append(worker)
        for worker in dict.fromkeys(dead):
            try:  # what it sent before dying still counts
                while worker.results.poll():
                    _handle(worker, worker.results.recv(), self.on_result)
            except (EOFError, OSError):
                pass
            worker.process.join(timeout=5)
            self.replace(worker, death_reason(worker.process.exitcode))

    def check_deadlines(self) -> None:
        now = time.monotonic()
        for worker in list(self.pool):
            status: Status = "render_failed"
            if not worker.ready and now - worker.last_activity > max(self.timeout, STARTUP_TIMEOUT_S):
                reason = f"the render worker did not start within {STARTUP_TIMEOUT_S:g} s"
            elif worker.ready and worker.outstanding and now - worker.last_activity > self.timeout:
                reason, status = f"timed out: no result within {self.timeout:g} s", "timeout"
            else:
                continue
            worker.process.kill()
            worker.process.join()
            self.replace(worker, reason, status)

    def stop(self, timeout: float = 10.0) -> None:
        for w in self.pool:
            w.stop(timeout=timeout)


def run_local(
    jobs: list[FileJob],
    scenes: dict[str, Scene],
    on_result: OnResult,
    workers: int = 1,
    backend: str | None = None,
    max_triangles: int = MAX_TRIANGLES,
    timeout: float = BATCH_FILE_TIMEOUT_S,
) -> None:
    """Render ``jobs``; ``on_result`` is called in the parent once per job, in completion order."""
    if not jobs:
        return
    engine = LocalEngine(scenes, min(workers, len(jobs)), backend, max_triangles, timeout)
    engine.run(jobs, on_result)
    engine.stop()


def _handle(worker: _Worker, message: tuple[Any, ...], on_result: OnResult) -> None:
    kind = message[0]
    worker.last_activity = time.monotonic()
    if kind == "ready":
        worker.ready = True
    elif kind == "fatal":
        raise GLUnavailable(message[1])
    elif kind == "done":
        index, results = message[1], message[2]
        for position, job in enumerate(worker.outstanding):
            if job.index == index:
                del worker.outstanding[position]
                break
        else:
            return
        worker.isolated = False
        on_result(job, results)
