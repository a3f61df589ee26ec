"""The Ray engine: the same job on a Ray cluster (``pip install 'facet[ray]'``).

One actor per worker owns a Renderer for its life (``num_gpus`` per actor for GPU nodes). The
driver reads each source file and streams the bytes to the actors in chunks, keeping a bounded
number of tasks in flight (ray.wait); actors parse, render and encode with the same pipeline as
the local workers and return the PNG bytes; the driver writes them atomically and appends the
manifest records, so the output folder and the manifest only have to exist where the driver runs.

An actor that dies is restarted by Ray; the files of its chunk are retried one at a time, and a
file that kills an actor on its own is recorded as failed.
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from .batch_plan import BatchError, Job
from .batch_worker import DEFAULT_MAX_TRIANGLES, Result, failed, run_pipeline, write_png
from .gl import GLUnavailable
from .scene import Scene

TASKS_PER_ACTOR = 2  # one running, one queued behind it
CHUNK_BYTES = 32 * 1024 * 1024
OnResult = Callable[[Job, list[Result]], None]


class ThumbActor:
    """Owns one Renderer, created on the thread that runs the tasks."""

    def __init__(self, scenes: dict[str, Scene], backend: str | None, max_triangles: int):
        self.scenes = scenes
        self.backend = backend
        self.max_triangles = max_triangles
        self.renderer: Any = None
        self.thread: int | None = None

    def _renderer(self) -> Any:
        if self.renderer is None or self.thread != threading.get_ident():
            import ray

            from .renderer import Renderer

            gpus = ray.get_gpu_ids()
            if gpus and "FACET_EGL_DEVICE" not in os.environ:  # render on the GPU Ray gave us
                os.environ["FACET_EGL_DEVICE"] = str(int(gpus[0]))

            self.renderer = Renderer(backend=self.backend)
            self.thread = threading.get_ident()
        return self.renderer

    def pid(self) -> int:
        return os.getpid()

    def render(self, chunk: list[tuple[Job, bytes]]) -> list[tuple[int, list[Result]]]:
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


def run_ray(
    jobs: list[Job],
    scenes: dict[str, Scene],
    on_result: OnResult,
    workers: int = 1,
    address: str | None = None,
    backend: str | None = None,
    max_triangles: int = DEFAULT_MAX_TRIANGLES,
    timeout: float = 300.0,
    gpus_per_actor: float = 0.0,
    chunk_files: int = 8,
) -> None:
    if not jobs:
        return
    try:
        import ray
        from ray.exceptions import GetTimeoutError, RayActorError, RayTaskError
    except ImportError as exc:
        raise BatchError("the ray engine needs Ray: pip install 'facet[ray]'") from exc
    started = _connect(ray, address, workers)
    remote: Any = ray.remote(num_cpus=1, num_gpus=gpus_per_actor, max_restarts=-1, max_task_retries=0)(
        ThumbActor
    )
    count = _actor_count(ray, min(workers, len(jobs)), gpus_per_actor)
    actors: list[Any] = [remote.remote(scenes, backend, max_triangles) for _ in range(count)]
    mode: int | None = None
    pending: deque[Job] = deque(jobs)
    suspects: deque[Job] = deque()
    inflight: dict[Any, tuple[int, list[Job], float]] = {}  # ref -> actor, jobs, deadline
    load = [0] * len(actors)
    isolated = [False] * len(actors)
    timed_out: set[Any] = set()

    def submit(actor: int, chunk: list[Job], alone: bool) -> None:
        payload = []
        for job in chunk:
            try:
                with open(job.source, "rb") as handle:
                    payload.append((job, handle.read()))
            except OSError as exc:
                on_result(job, failed(job, f"cannot read the file: {exc.strerror or exc}"))
        if payload:
            ahead = sum(len(c) for a, c, _ in inflight.values() if a == actor)  # queued before it
            ref = actors[actor].render.remote(payload)
            deadline = time.monotonic() + timeout * (len(payload) + ahead)
            inflight[ref] = (actor, [job for job, _ in payload], deadline)
            load[actor] += 1
            isolated[actor] = alone

    def take_chunk() -> list[Job]:
        chunk: list[Job] = []
        size = 0
        while pending and len(chunk) < chunk_files and size < CHUNK_BYTES:
            chunk.append(pending.popleft())
            try:
                size += os.path.getsize(chunk[-1].source)
            except OSError:
                pass
        return chunk

    def store(results: list[Result]) -> None:
        for result in results:
            if result.status == "ok" and result.data is not None:
                t0 = time.perf_counter()
                try:
                    write_png(result.output.path, result.data, mode)
                    result.timings["write"] = time.perf_counter() - t0
                except OSError as exc:
                    result.status, result.reason = "failed", f"cannot write {result.output.rel}: {exc}"
                result.data = None

    try:
        from .batch_worker import _file_mode

        mode = _file_mode()
        while pending or suspects or inflight:
            for actor in range(len(actors)):
                if load[actor] == 0 and suspects:
                    submit(actor, [suspects.popleft()], True)
                while not isolated[actor] and pending and load[actor] < TASKS_PER_ACTOR:
                    submit(actor, take_chunk(), False)
            if not inflight:
                continue
            ready, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
            for ref in ready:
                actor, chunk, _ = inflight.pop(ref)
                load[actor] -= 1
                isolated[actor] = False
                try:
                    for index, results in ray.get(ref):
                        store(results)
                        on_result(next(job for job in chunk if job.index == index), results)
                except GLUnavailable as exc:  # no actor can render: stop, as the local engine does
                    lines = [line for line in str(exc).splitlines() if line.strip()]
                    raise GLUnavailable(lines[-1].removeprefix("app.gl.GLUnavailable: ")) from None
                except RayActorError:
                    reason = f"timed out: no result within {timeout:g} s" if ref in timed_out else (
                        "the render actor died")
                    if len(chunk) == 1:
                        on_result(chunk[0], failed(chunk[0], reason))
                    else:
                        suspects.extend(chunk)
                except (RayTaskError, GetTimeoutError) as exc:
                    for job in chunk:
                        on_result(job, failed(job, f"Ray task failed: {str(exc).splitlines()[0][:200]}"))
            now = time.monotonic()
            for ref, (actor, _chunk, deadline) in inflight.items():
                if now > deadline and ref not in timed_out:
                    timed_out.add(ref)
                    ray.kill(actors[actor], no_restart=False)
    finally:
        for handle in actors:
            ray.kill(handle)
        if started:
            ray.shutdown()

