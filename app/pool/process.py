"""The parent's handle on one render worker process: start it and wait for its hello, exchange one
message under a deadline while watching the process sentinel (a SIGSEGV, SIGABRT or SIGKILL is seen
the moment it happens) and its resident memory, stop it. A worker holds no secret in its
environment, whichever way it starts (app/pool/isolation.py).

Workers start from a fork server (``FACET_WORKER_START_METHOD=forkserver``, the default) that has
imported the renderer's modules once, so a replacement worker is up in a few hundred milliseconds
instead of re-importing numpy, trimesh and moderngl; the fork server itself holds no GL context
(none is created before a worker's own GLRenderer). ``spawn`` starts each from a fresh interpreter."""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
import os
import time
from multiprocessing.connection import Connection, wait
from typing import Any

from app.common.supervision import exit_text
from app.pool.child import WorkerConfig, worker_main
from app.pool.isolation import worker_environment
from app.pool.messages import Reply, Request, Started, StartFailed
from app.settings import MiB
from app.settings.service import Settings

PRELOAD = [worker_main.__module__]  # the worker's module imports all it runs (app/pool/child.py)


class WorkerDied(Exception):
    """The worker is gone or must go: ``reason`` is the restart label (crash, deadline, rss, start)."""

    def __init__(self, reason: str, detail: str):
        super().__init__(detail)
        self.reason, self.detail = reason, detail


def rss_bytes(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/statm") as handle:
            return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


def open_fds(pid: int) -> int:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return 0


def _start(proc: Any, settings: Settings) -> None:
    """Start ``proc`` so that it holds no secret: the fork server (started once) or a ``spawn``
    worker is exec'd with the allow-listed environment (app/pool/isolation.py)."""
    if settings.worker_start_method == "forkserver":
        with worker_environment(settings):
            multiprocessing.forkserver.ensure_running()  # a no-op once it runs
        proc.start()
    else:
        with worker_environment(settings):
            proc.start()


class WorkerProcess:
    """A started worker (``spawn`` raises WorkerDied when it does not come up)."""

    def __init__(self, proc: Any, conn: Connection):
        self.proc, self.conn = proc, conn
        self.pid: int = proc.pid

    @classmethod
    def spawn(cls, index: int, settings: Settings) -> WorkerProcess:
        ctx: Any = multiprocessing.get_context(settings.worker_start_method)
        if settings.worker_start_method == "forkserver":
            ctx.set_forkserver_preload(PRELOAD)  # used when the fork server starts (the first worker)
        parent, child = ctx.Pipe(duplex=True)
        proc = ctx.Process(
            target=worker_main,
            args=(child, WorkerConfig.from_settings(settings)),
            name=f"facet-worker-{index}",
            daemon=True,
        )
        try:
            _start(proc, settings)
        except Exception as exc:  # EAGAIN, ENOMEM, a broken interpreter: the slot lives on
            child.close()
            parent.close()
            raise WorkerDied("start", f"could not start a worker process: {exc}") from exc
        child.close()
        worker = cls(proc, parent)
        ready = wait([parent, proc.sentinel], timeout=settings.worker_start_timeout_s)
        message: Started | StartFailed | None = None
        if parent in ready:
            try:
                message = parent.recv()
            except (EOFError, OSError):
                message = None
        if not isinstance(message, Started):
            detail = message.error if isinstance(message, StartFailed) else ""
            worker.kill()
            raise WorkerDied("start", detail or f"worker did not start ({exit_text(proc.exitcode)})")
        rss_mb = worker.rss() / MiB
        if rss_mb > settings.worker_rss_limit_mb:
            worker.kill()
            raise WorkerDied("start", f"a fresh worker uses {rss_mb:.0f} MB, over the RSS ceiling")
        return worker

    def alive(self) -> bool:
        return bool(self.proc.is_alive())

    def rss(self) -> int:
        return rss_bytes(self.pid)

    def open_fds(self) -> int:
        return open_fds(self.pid)

    def exchange(self, message: Request, deadline: float, rss_limit: float) -> Reply:
        """Send one job, wait for its reply; WorkerDied on a crash, a deadline or RSS over the limit."""
        try:
            self.conn.send(message)
        except OSError as exc:
            gone = f"the render worker was gone ({exit_text(self.proc.exitcode)})"
            raise WorkerDied("crash", gone) from exc
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise WorkerDied("deadline", "the render ran past its deadline; its worker was replaced")
            ready = wait([self.conn, self.proc.sentinel], timeout=min(remaining, 0.1))
            if self.conn in ready:
                try:
                    return self.conn.recv()
                except (EOFError, OSError):
                    pass
            if ready:
                self.proc.join(1)
                raise WorkerDied(
                    "crash", f"the render worker died during the render ({exit_text(self.proc.exitcode)})"
                )
            if self.rss() > rss_limit:
                raise WorkerDied("rss", "the render worker grew past its memory ceiling; it was replaced")

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.conn.close()

    def stop(self) -> None:
        """Graceful: ask the worker to exit, then make sure it has."""
        try:
            self.conn.send(None)
        except OSError:
            pass
        self.proc.join(5)
        self.kill()
