"""The Ray engine: the same job on a Ray cluster (``pip install 'facet[ray]'``).

One actor per worker owns a GLRenderer for its life (``num_gpus`` per actor for GPU nodes). The
driver reads each source file and streams the bytes to the actors in chunks, keeping a bounded
number of tasks in flight (ray.wait); actors parse, render and encode with the same pipeline as
the local workers and return the PNG bytes; the driver writes them atomically and appends the
manifest records, so the output folder and the manifest only have to exist where the driver runs.

An actor that dies (or is killed at a deadline) is restarted by Ray. Every task it had, the one
running and the ones queued behind it, is retried one file at a time; only a file that kills or
outlasts an actor while it runs alone on it is recorded as failed, so a file queued behind a bad
one is never blamed for it.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from app.batch.plan import BatchError, FileJob
from app.batch.stages import Result, Source, failed, file_mode, read_source, run_pipeline, write_png
from app.common.errors import MeshError
from app.gpu import GLRenderer, GLUnavailable
from app.scene import Scene
from app.settings import BATCH_FILE_TIMEOUT_S, MAX_TRIANGLES, GLSettings

TASKS_PER_ACTOR = 2  # one running, one queued behind it
STARTUP_TIMEOUT = 120.0  # seconds for an actor to start (or restart) and create its renderer
MAX_STARTUP_DEATHS = 3
CHUNK_BYTES = 32 * 1024 * 1024
OnResult = Callable[[FileJob, list[Result]], None]


class ThumbActor:
    """Owns one GLRenderer, created on the thread that runs the tasks."""

    def __init__(self, scenes: dict[str, Scene], backend: str | None, max_triangles: int):
        self.scenes = scenes
        self.backend = backend
        self.max_triangles = max_triangles
        self.renderer: GLRenderer | None = None

    def _renderer(self) -> GLRenderer:
        if self.renderer is None or self.renderer.thread != threading.get_ident():
            import ray  # in the actor's process, which Ray started

            gpus = ray.get_gpu_ids()
            chosen = GLSettings.from_env().egl_device  # FACET_EGL_DEVICE wins over the GPU Ray gave us
            device = int(gpus[0]) if gpus and chosen is None else None
            self.renderer = GLRenderer(backend=self.backend, egl_device=device)
        return self.renderer

    def ready(self) -> int:
        """Create the GLRenderer now (the driver sends work only to actors that answered)."""
        self._renderer()
        return os.getpid()

    def render(self, chunk: list[tuple[FileJob, Source]]) -> list[tuple[int, list[Result]]]:
        data = {job.index: payload for job, payload in chunk}
        done: list[tuple[int, list[Result]]] = []
        run_pipeline(
            [job for job, _ in chunk],
            lambda job: data[job.index],
            self._renderer(),
            self.scenes,
            None,
            lambda job, results: done.append((job.index, results)),
            self.max_triangles,
        )
        return done


def _connect(ray: Any, address: str | None, actors: int) -> bool:
    """Join (or start) a cluster; True if this call started Ray and must shut it down."""
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if address == "local":
        # a one-machine cluster: every Ray process on loopback (Ray's own switch for laptops;
        # without it the agents and workers use the machine's network address)
        os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        ray.init(address="local", num_cpus=max(1, actors), include_dashboard=False,
                 _node_ip_address="127.0.0.1", log_to_driver=False)
    else:
        ray.init(address=address, log_to_driver=False)
    return True


def _actor_count(ray: Any, wanted: int, gpus_per_actor: float) -> int:
    """No more actors than the cluster can place (they would wait for resources forever)."""
    resources = ray.cluster_resources()
    fits = int(resources.get("CPU", 1))
    if gpus_per_actor > 0:
        fits = min(fits, int(resources.get("GPU", 0) / gpus_per_actor))
        if fits < 1:
            raise BatchError(f"the Ray cluster has no GPU for --ray-gpus-per-actor {gpus_per_actor:g}")
    return max(1, min(wanted, fits))


@dataclass
class _Task:
    """One render task in flight on an actor."""

    actor: int
    jobs: list[FileJob]
    deadline: float  # time.monotonic()
    solo: bool  # one file with nothing queued ahead on its actor: a death is its own
    timed_out: bool = False  # its actor was killed at the deadline


class _Driver:
    """Feeds ready actors, collects results, supervises deaths and deadlines."""

    def __init__(self, ray: Any, actors: list[Any], jobs: list[FileJob], on_result: OnResult,
                 timeout: float, chunk_files: int):
        from ray.exceptions import RayActorError, RayTaskError

        self.ray, self.actors, self.on_result = ray, actors, on_result
        self.timeout, self.chunk_files = timeout, chunk_files
        self.actor_error, self.task_error = RayActorError, RayTaskError
        self.pending: deque[FileJob] = deque(jobs)
        self.suspects: deque[FileJob] = deque()
        self.inflight: dict[Any, _Task] = {}  # by the ref of its result
        self.starting: dict[Any, tuple[int, float]] = {}  # ready() ref -> actor, deadline
        self.ready = [False] * len(actors)
        self.load = [0] * len(actors)
        self.isolated = [False] * len(actors)
        self.startup_deaths = 0
        self.mode = file_mode()
        for actor in range(len(actors)):
            self.start(actor)

    def start(self, actor: int) -> None:
        self.ready[actor] = False
        if all(a != actor for a, _ in self.starting.values()):
            deadline = time.monotonic() + max(self.timeout, STARTUP_TIMEOUT)
            self.starting[self.actors[actor].ready.remote()] = (actor, deadline)

    def run(self) -> None:
        while self.pending or self.suspects or self.inflight:
            self.feed()
            refs = [*self.inflight, *self.starting]
            done, _ = self.ray.wait(refs, num_returns=1, timeout=1.0) if refs else ([], [])
            for ref in done:
                if ref in self.starting:
                    self.started(ref)
                else:
                    self.finished(ref)
            self.check_deadlines()

    def feed(self) -> None:
        for actor in range(len(self.actors)):
            if not self.ready[actor]:
                continue
            if self.load[actor] == 0 and self.suspects:
                self.submit(actor, [self.suspects.popleft()], alone=True)
            while not self.isolated[actor] and self.pending and self.load[actor] < TASKS_PER_ACTOR:
                self.submit(actor, self.take_chunk(), alone=False)

    def take_chunk(self) -> list[FileJob]:
        chunk: list[FileJob] = []
        size = 0
        while self.pending and len(chunk) < self.chunk_files and size < CHUNK_BYTES:
            chunk.append(self.pending.popleft())
            try:
                size += os.path.getsize(chunk[-1].source)
            except OSError:
                pass
        return chunk

    def submit(self, actor: int, chunk: list[FileJob], alone: bool) -> None:
        payload = []
        for job in chunk:
            try:
                payload.append((job, read_source(job)))  # the file and the siblings it names
            except MeshError as exc:
                self.on_result(job, failed(job, f"{exc.message} (status {exc.status})"))
        if payload:
            ahead = sum(len(t.jobs) for t in self.inflight.values() if t.actor == actor)  # queued before it
            ref = self.actors[actor].render.remote(payload)
            deadline = time.monotonic() + self.timeout * (len(payload) + ahead)
            jobs = [job for job, _ in payload]
            self.inflight[ref] = _Task(actor, jobs, deadline, solo=len(jobs) == 1 and ahead == 0)
            self.load[actor] += 1
            self.isolated[actor] = alone

    def started(self, ref: Any) -> None:
        actor, _ = self.starting.pop(ref)
        try:
            self.ray.get(ref)
        except GLUnavailable as exc:  # no actor can render: stop, as the local engine does
            raise GLUnavailable(_last_line(exc)) from None
        except self.actor_error as exc:
            self.startup_deaths += 1
            if self.startup_deaths >= MAX_STARTUP_DEATHS:
                raise GLUnavailable(f"render actors die while starting: {_last_line(exc)}") from None
            self.start(actor)
            return
        self.ready[actor] = True
        self.startup_deaths = 0

    def finished(self, ref: Any) -> None:
        task = self.inflight.pop(ref)
        actor, chunk = task.actor, task.jobs
        self.load[actor] -= 1
        self.isolated[actor] = False
        try:
            for index, results in self.ray.get(ref):
                self.store(results)
                self.on_result(next(job for job in chunk if job.index == index), results)
        except GLUnavailable as exc:
            raise GLUnavailable(_last_line(exc)) from None
        except self.actor_error:
            self.start(actor)  # Ray restarts it; no work until it answers again
            if task.solo:  # it ran alone: the death or the deadline is its own
                if task.timed_out:
                    reason = f"timed out: no result within {self.timeout:g} s"
                else:
                    reason = "the render actor died"
                self.on_result(chunk[0], failed(chunk[0], reason))
            else:
                self.suspects.extend(chunk)  # retried one at a time
        except self.task_error as exc:
            for job in chunk:
                self.on_result(job, failed(job, f"Ray task failed: {_last_line(exc)[:200]}"))

    def store(self, results: list[Result]) -> None:
        for result in results:
            if result.status == "ok" and result.data is not None:
                t0 = time.perf_counter()
                try:
                    write_png(result.output, result.data, self.mode)
                    result.timings["write"] = time.perf_counter() - t0
                except OSError as exc:
                    result.status, result.reason = "failed", f"cannot write {result.output.rel}: {exc}"
                result.data = None

    def check_deadlines(self) -> None:
        now = time.monotonic()
        for task in self.inflight.values():
            if now > task.deadline and not task.timed_out:
                task.timed_out = True
                self.ray.kill(self.actors[task.actor], no_restart=False)
        for _actor, deadline in self.starting.values():
            if now > deadline:
                raise GLUnavailable(f"a render actor did not start within {STARTUP_TIMEOUT:g} s")


def _last_line(exc: BaseException) -> str:
    lines = [line for line in str(exc).splitlines() if line.strip()]
    return lines[-1].removeprefix("app.gpu.context.GLUnavailable: ") if lines else type(exc).__name__


def run_ray(
    jobs: list[FileJob],
    scenes: dict[str, Scene],
    on_result: OnResult,
    workers: int = 1,
    address: str | None = None,
    backend: str | None = None,
    max_triangles: int = MAX_TRIANGLES,
    timeout: float = BATCH_FILE_TIMEOUT_S,
    gpus_per_actor: float = 0.0,
    chunk_files: int = 8,
) -> None:
    """Render ``jobs`` on Ray actors; ``on_result`` is called on the driver once per job."""
    if not jobs:
        return
    try:
        import ray
    except ImportError as exc:
        raise BatchError("the ray engine needs Ray: pip install 'facet[ray]'") from exc
    started = _connect(ray, address, workers)
    actors: list[Any] = []
    try:
        remote: Any = ray.remote(num_cpus=1, num_gpus=gpus_per_actor, max_restarts=-1, max_task_retries=0)(
            ThumbActor
        )
        count = _actor_count(ray, min(workers, len(jobs)), gpus_per_actor)
        actors = [remote.remote(scenes, backend, max_triangles) for _ in range(count)]
        _Driver(ray, actors, jobs, on_result, timeout, chunk_files).run()
    finally:
        for handle in actors:
            ray.kill(handle)
        if started:
            ray.shutdown()
