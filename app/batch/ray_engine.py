"""The Ray engine: the same job as a Ray Data pipeline (``pip install 'facet[ray]'``).

    ray.data.from_items(jobs) -> map_batches(Renderer, actor pool) -> records -> the driver's manifest

The driver only plans: it lists the sources (or reads them from ``--from-list``), names the
outputs and hands Ray Data the job list (paths and output names: a few hundred bytes a file).
Each actor of the pool is a ``Renderer``: it owns the same supervised render worker as the local
engine (app/batch/local_engine.py: one process with one GL context, warm for the actor's life,
replaced when a mesh kills it), which reads the mesh and its siblings from where the actor runs
and writes the PNGs itself. What comes back to the driver is the results (a few hundred bytes an
output), which it appends to the manifest: no mesh or image bytes pass through the driver.

Attempts are finite. A file that kills the render worker or outlasts ``timeout`` is recorded by the
actor's supervisor exactly as on one machine (``render_failed`` / ``timeout``) after at most
``WORKER_ATTEMPTS`` tries; an actor lost with its node (or killed) has its whole batch retried by
Ray Data on another actor, at most ``ACTOR_ATTEMPTS`` times; a batch that fails that often is
recorded as ``render_failed`` on the driver. Only a cluster that cannot make a GL context at all
stops the job (GLUnavailable), as on one machine.
"""

from __future__ import annotations

import os
import pickle
from collections.abc import Callable, Iterator
from typing import Any

from app.batch.local_engine import LocalEngine
from app.batch.manifest import Record
from app.batch.plan import BatchError, FileJob
from app.batch.stages import failed
from app.common.files import sync_filesystem
from app.common.supervision import ACTOR_ATTEMPTS, WORKER_ATTEMPTS
from app.gpu import GLUnavailable
from app.scene import Scene
from app.settings import BATCH_FILE_TIMEOUT_S, MAX_TRIANGLES

OnResult = Callable[[FileJob, list[Record]], None]
LOST = f"its Ray actor was lost {ACTOR_ATTEMPTS} times (a node left or the actor was killed)"
__all__ = ["ACTOR_ATTEMPTS", "WORKER_ATTEMPTS", "Renderer", "run_ray"]


class Renderer:
    """The callable class of the actor pool: one supervised render worker for the actor's life.

    Called with a batch of rows ``{"job": [pickled FileJob, ...]}``; returns one row per job,
    ``{"index": job index, "results": pickled list[Record]}``, or a single row with ``fatal`` set
    when no GL context can be made here. The PNGs are written (and synced: ``syncfs`` of the
    output folder on this node) before the rows are returned."""

    def __init__(self, scenes: dict[str, Scene], backend: str | None, max_triangles: int, timeout: float):
        self.engine = LocalEngine(scenes, 1, backend, max_triangles, timeout)

    def __call__(self, batch: dict[str, Any]) -> dict[str, list[Any]]:
        jobs: list[FileJob] = [pickle.loads(item) for item in batch["job"]]
        done: list[tuple[FileJob, list[Record]]] = []
        try:
            self.engine.run(jobs, lambda job, results: done.append((job, results)))
        except GLUnavailable as exc:
            return {"index": [-1], "results": [b""], "fatal": [str(exc)]}
        for outdir in {o.outdir for job, _ in done for o in job.outputs if o.outdir}:
            sync_filesystem(outdir)  # this node's PNGs are durable before their records leave
        return {
            "index": [job.index for job, _ in done],
            "results": [pickle.dumps(results) for _, results in done],
            "fatal": [""] * len(done),
        }

    def __del__(self) -> None:
        engine = getattr(self, "engine", None)
        if engine is not None:
            engine.stop(timeout=0)


def _connect(ray: Any, address: str | None, actors: int) -> bool:
    """Join (or start) a cluster; True if this call started Ray and must shut it down."""
    if ray.is_initialized():
        return False
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    if address == "local":
        # a one-machine cluster: every Ray process on loopback (Ray's own switch for laptops)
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


def _dataset(ray: Any, jobs: list[FileJob], renderer: type, constructor: dict[str, Any], actors: int,
             gpus_per_actor: float, chunk_files: int) -> Any:
    """The pipeline: the job list in blocks of ``chunk_files``, through an actor pool of
    ``actors`` renderers (Ray Data streams it: a few blocks in flight per actor, backpressure)."""
    context = ray.data.DataContext.get_current()
    context.enable_progress_bars = False
    context.max_errored_blocks = len(jobs)  # a batch lost ACTOR_ATTEMPTS times is recorded, not fatal
    items = [{"job": pickle.dumps(job)} for job in jobs]
    blocks = max(1, -(-len(items) // max(1, chunk_files)))
    return ray.data.from_items(items, override_num_blocks=blocks).map_batches(
        renderer,
        batch_size=max(1, chunk_files),
        compute=ray.data.ActorPoolStrategy(size=actors),
        fn_constructor_kwargs=constructor,
        batch_format="numpy",
        num_cpus=1,
        num_gpus=gpus_per_actor or None,
        max_restarts=-1,
        max_task_retries=ACTOR_ATTEMPTS - 1,
    )


def _rows(dataset: Any) -> Iterator[tuple[int, bytes, str]]:
    for row in dataset.iter_rows():
        yield int(row["index"]), bytes(row["results"]), str(row["fatal"])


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
    renderer: type | None = None,
) -> None:
    """Render ``jobs`` on a Ray Data actor pool; ``on_result`` is called on the driver once per
    job, in completion order (a job whose batch was lost too often gets a render_failed result).
    ``renderer``: the actors' callable class (default ``Renderer``; tests give a subclass)."""
    if not jobs:
        return
    try:
        import ray
        import ray.data
    except ImportError as exc:
        raise BatchError("the ray engine needs Ray Data: pip install 'facet[ray]'") from exc
    started = _connect(ray, address, workers)
    try:
        actors = _actor_count(ray, min(workers, -(-len(jobs) // max(1, chunk_files))), gpus_per_actor)
        constructor = {"scenes": scenes, "backend": backend, "max_triangles": max_triangles,
                       "timeout": timeout}
        by_index = {job.index: job for job in jobs}
        dataset = _dataset(ray, jobs, renderer or Renderer, constructor, actors, gpus_per_actor, chunk_files)
        for index, results, fatal in _rows(dataset):
            if fatal:
                raise GLUnavailable(fatal)
            job = by_index.pop(index, None)
            if job is not None:  # a batch retried after its actor was lost may come back twice
                on_result(job, pickle.loads(results))
        for job in by_index.values():
            on_result(job, failed(job, LOST, status="render_failed"))
    finally:
        if started:
            ray.shutdown()
