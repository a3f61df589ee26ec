"""The local engine: N worker processes ("spawn"), each owning a GLRenderer for its whole life,
fed a few jobs ahead over a pipe and supervised by the parent, which only schedules.

Supervision: a worker that dies (native crash, OOM kill) or stays silent past the timeout is
replaced. If it held one job, that file is recorded as failed with the reason; if it held
several (it works on a few at once), they are retried one at a time on a fresh worker, so only
the file that really kills a worker is recorded as failed.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import time
from collections import deque
from collections.abc import Callable
from multiprocessing.connection import wait
from typing import Any

from app.batch.plan import FileJob
from app.batch.stages import Result, failed, worker_main
from app.gpu import GLUnavailable
from app.scene import Scene
from app.settings import BATCH_FILE_TIMEOUT_S, MAX_TRIANGLES

JOBS_AHEAD = 3  # jobs in flight per worker: one parsing, one rendering, one encoding
MAX_STARTUP_DEATHS = 3
STARTUP_TIMEOUT = 120.0  # seconds for a worker to import, create its GL context and say "ready"
OnResult = Callable[[FileJob, list[Result]], None]


class _Worker:
    def __init__(self, ctx: Any, args: tuple[Any, ...]):
        job_read, self.jobs = ctx.Pipe(duplex=False)
        self.results, result_write = ctx.Pipe(duplex=False)
        self.process = ctx.Process(target=worker_main, args=(job_read, result_write, *args, os.getpid()),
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


def _death_reason(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            return f"the render worker died (signal {signal.Signals(-exitcode).name})"
        except ValueError:
            return f"the render worker died (signal {-exitcode})"
    return f"the render worker died (exit status {exitcode})"


class _Supervisor:
    """The parent's loop: feed the workers, collect results, replace the dead and the silent."""

    def __init__(self, jobs: list[FileJob], scenes: dict[str, Scene], on_result: OnResult, workers: int,
                 backend: str | None, max_triangles: int, timeout: float):
        self.ctx = multiprocessing.get_context("spawn")
        self.args = (scenes, backend, max_triangles)
        self.on_result, self.timeout = on_result, timeout
        self.pending: deque[FileJob] = deque(jobs)
        self.suspects: deque[FileJob] = deque()
        self.pool = [_Worker(self.ctx, self.args) for _ in range(max(1, min(workers, len(jobs))))]
        self.startup_deaths = 0

    def busy(self) -> bool:
        return bool(self.pending or self.suspects or any(w.outstanding for w in self.pool))

    def replace(self, worker: _Worker, reason: str) -> None:
        held = worker.outstanding
        if not worker.ready:  # it died starting up: not the fault of the files it was given
            (self.suspects if worker.isolated else self.pending).extendleft(reversed(held))
        elif held and (worker.isolated or len(held) == 1):
            self.on_result(held[0], failed(held[0], reason))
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
            self.replace(worker, _death_reason(worker.process.exitcode))

    def check_deadlines(self) -> None:
        now = time.monotonic()
        for worker in list(self.pool):
            if not worker.ready and now - worker.last_activity > max(self.timeout, STARTUP_TIMEOUT):
                reason = f"the render worker did not start within {STARTUP_TIMEOUT:g} s"
            elif worker.ready and worker.outstanding and now - worker.last_activity > self.timeout:
                reason = f"timed out: no result within {self.timeout:g} s"
            else:
                continue
            worker.process.kill()
            worker.process.join()
            self.replace(worker, reason)

    def stop(self, timeout: float = 10.0) -> None:
        for w in self.pool:
            w.stop(timeout=timeout)


def run_local(
    jobs: list[FileJob],
    scenes: dict[str, Scene],
    on_result: Callable[[FileJob, list[Result]], None],
    workers: int = 1,
    backend: str | None = None,
    max_triangles: int = MAX_TRIANGLES,
    timeout: float = BATCH_FILE_TIMEOUT_S,
) -> None:
    """Render ``jobs``; ``on_result`` is called in the parent once per job, in completion order."""
    if not jobs:
        return
    run = _Supervisor(jobs, scenes, on_result, workers, backend, max_triangles, timeout)
    try:
        while run.busy():
            run.feed()
            run.collect()
            run.check_deadlines()
    except BaseException:  # Ctrl-C, or no GL: what the workers hold would go unrecorded anyway
        run.stop(timeout=0)
        raise
    run.stop()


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
