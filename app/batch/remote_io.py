"""Remote reads and writes kept in flight while a worker parses, renders and encodes.

A GET or PUT on an object store takes tens of milliseconds of waiting (a local open or rename,
tens of microseconds); done on the loader or writer thread, it would stall the worker's pipeline
(app/batch/stages.py) once per file. ``read_ahead`` fetches up to ``depth`` remote sources ahead
of the parser, in order, from a feeder thread (the jobs' pipe may block it, not the loader).
``WriteBehind`` runs up to ``depth`` remote writes at once on a small thread pool (fsspec's
backends are thread-safe and share one event loop), and a job's results are sent only once every
one of its writes has returned: a manifest record never precedes its PNG. A write that fails
turns its result into a failed one with the reason. Local outputs are written on the calling
thread as before.
"""

from __future__ import annotations

import functools
import os
import queue
import threading
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

REMOTE_WRITES_IN_FLIGHT = 8  # per worker process
REMOTE_READS_AHEAD = 4  # sources fetched ahead of the parser, per worker process
_END = object()


def read_ahead(jobs: Iterable[Any], fetch: Callable[[Any], Any],
               depth: int = REMOTE_READS_AHEAD) -> Iterator[tuple[Any, Callable[[], Any]]]:
    """(job, fetched) in the order of ``jobs``; ``fetched()`` returns ``fetch(job)`` or raises
    what it raised. A remote job (``"://"`` in its source) is fetched on a pool, at most ``depth``
    not yet taken; a local one when ``fetched`` is called. An error of ``jobs`` itself is raised."""
    pool = ThreadPoolExecutor(depth, thread_name_prefix="facet-get")
    slots = threading.BoundedSemaphore(depth)
    ready: queue.Queue[Any] = queue.Queue()

    def taken(future: Future[Any]) -> Any:
        try:
            return future.result()
        finally:
            slots.release()

    def feed() -> None:
        try:
            for job in jobs:
                if "://" in job.source:
                    slots.acquire()
                    ready.put((job, functools.partial(taken, pool.submit(fetch, job))))
                else:
                    ready.put((job, functools.partial(fetch, job)))
        except BaseException as exc:  # the job source failed (a lost pipe)
            ready.put(exc)
        finally:
            ready.put(_END)

    threading.Thread(target=feed, name="facet-feed", daemon=True).start()
    try:
        while (item := ready.get()) is not _END:
            if isinstance(item, BaseException):
                raise item
            yield item
    finally:
        pool.shutdown(wait=False)


class WriteBehind:
    """``store(output, png)`` and ``finish(job, results)`` for ``run_pipeline``; ``close()``
    waits for every write and send. ``write(output, png)`` does one write; ``send(job, results)``
    reports a job; ``failed(result, exc)`` is the failed result of a write that raised."""

    def __init__(self, write: Callable[[Any, bytes], None], send: Callable[[Any, list[Any]], None],
                 failed: Callable[[Any, BaseException], Any], depth: int = REMOTE_WRITES_IN_FLIGHT):
        self.write, self.send, self.failed = write, send, failed
        self.pool = ThreadPoolExecutor(depth, thread_name_prefix="facet-put")
        self.slots = threading.BoundedSemaphore(depth)
        self.writes: dict[int, Future[None]] = {}  # id(output) -> its write, for the current job
        self.sends: queue.Queue[Any] = queue.Queue()
        self.lock = threading.Lock()  # one send at a time (a pipe is not thread-safe)
        self.sender = threading.Thread(target=self._send_when_written, name="facet-sent", daemon=True)
        self.sender.start()

    def store(self, output: Any, png: bytes) -> None:
        if "://" not in output.outdir:
            self.write(output, png)
            return
        self.slots.acquire()  # at most ``depth`` in flight: backpressure on the writer thread
        future = self.pool.submit(self.write, output, png)
        future.add_done_callback(lambda _: self.slots.release())
        self.writes[id(output)] = future

    def finish(self, job: Any, results: list[Any]) -> None:
        writes, self.writes = self.writes, {}
        if writes:
            self.sends.put((job, results, writes))
        else:
            with self.lock:
                self.send(job, results)

    def _send_when_written(self) -> None:
        while (item := self.sends.get()) is not None:
            job, results, writes = item
            final = []
            for result in results:
                write = writes.get(id(result.output))
                error = write.exception() if write is not None else None
                final.append(result if error is None else self.failed(result, error))
            with self.lock:
                try:
                    self.send(job, final)
                except (BrokenPipeError, EOFError, OSError):  # the parent is gone
                    pass

    def close(self) -> None:
        self.sends.put(None)
        self.sender.join()
        self.pool.shutdown(wait=True)


STORAGE_ENV_PREFIXES = ("AWS_", "GOOGLE_", "GCE_", "AZURE_", "FSSPEC_")  # each backend's standard chain


def storage_env() -> dict[str, str]:
    """This process's storage credentials and endpoints (each backend's standard chain)."""
    return {k: v for k, v in os.environ.items() if k.startswith(STORAGE_ENV_PREFIXES)}


def adopt_storage_env(env: dict[str, str]) -> None:
    """Make ``env`` this process's storage environment (a fork server's child starts with the
    server's, from whenever it started, not the batch's)."""
    for name in [n for n in os.environ if n.startswith(STORAGE_ENV_PREFIXES)]:
        os.environ.pop(name)
    os.environ.update(env)
