"""Batch thumbnails, the Python API behind ``facet thumbs``.

    from app.batch import thumbnails
    summary = thumbnails(["models/"], "thumbs/", jobs=2, views="iso,top", size=256)

Finds the mesh files (app.batch_plan), leaves out what the manifest says is up to date, renders
the rest on the local process pool (app.batch_local) or on Ray actors (app.batch_ray), and
appends one manifest record per output as each file finishes (app.manifest). Every PNG is
written atomically (hidden temp file ``.<name>.png.<random>.tmp`` in the target folder, fsync,
rename); temp files a killed run left behind are removed by the next run, which holds an
exclusive lock on the output folder so that two runs never write into one folder at once.
"""

from __future__ import annotations

import os
import re
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from app.batch.listing import listed_sources
from app.batch.local_engine import LocalEngine
from app.batch.manifest import ManifestWriter, Record, now, read_records
from app.batch.plan import BatchError, FileJob, discover, parse_views, plan, view_scene
from app.batch.ray_engine import run_ray
from app.scene import Scene
from app.settings import BATCH_FILE_TIMEOUT_S, MAX_TRIANGLES

__all__ = ["BatchError", "Failure", "Summary", "thumbnails"]

MANIFEST_NAME = "manifest.jsonl"
# app.files.write_atomic's temp names, of each image format's files
_STALE_TEMP = re.compile(r"^\..+\.(png|webp|avif|jpg)\.[A-Za-z0-9_]+\.tmp$")


@dataclass(frozen=True)
class Failure:
    source: str
    output: str
    view: str
    reason: str


@dataclass
class Summary:
    """Counts are of thumbnails (outputs): a file with three views counts three times."""

    succeeded: int = 0
    skipped: int = 0  # up to date already
    failed: int = 0
    failures: list[Failure] = field(default_factory=list)
    elapsed: float = 0.0  # seconds, planning and worker start-up included
    files: int = 0  # source files found
    manifest: str = ""
    engine: str = "local"

    @property
    def thumbnails_per_s(self) -> float:
        return self.succeeded / self.elapsed if self.elapsed > 0 else 0.0

    @property
    def ok(self) -> bool:
        return self.failed == 0

    def line(self) -> str:
        return (
            f"{self.succeeded} succeeded, {self.skipped} skipped, {self.failed} failed "
            f"({self.files} files) in {self.elapsed:.1f} s, {self.thumbnails_per_s:.1f} thumbnails/s "
            f"[{self.engine}]; manifest {self.manifest}"
        )


def base_scene(
    scene: Scene | Mapping[str, Any] | None, size: int | tuple[int, int] | None, shading: str | None
) -> Scene:
    """The scene with the size and shading overrides applied (validated). Without a scene: the
    studio preset (thumbnails that read well on their own; app/scene/presets.py)."""
    if isinstance(scene, Scene):
        data = scene.model_dump()
    else:
        data = dict(scene) if scene is not None else {"preset": "studio"}
    if size is not None:
        width, height = (size, size) if isinstance(size, int) else size
        data["output"] = {**dict(data.get("output") or {}), "width": width, "height": height}
    if shading is not None:
        data["shading"] = shading
    return Scene.model_validate(data)


@contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An exclusive flock on the output folder itself; released by the kernel if we are killed."""
    try:
        import fcntl
    except ImportError:  # not POSIX: no lock
        yield
        return
    fd = os.open(folder, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            raise BatchError(f"{folder}: another facet thumbs run is writing to this folder") from exc
        yield
    finally:
        os.close(fd)


def remove_stale_temps(folder: Path) -> int:
    """Delete the temp files of writes that a killed run never finished."""
    removed = 0
    for root, _dirs, files in os.walk(folder):
        for name in files:
            if _STALE_TEMP.match(name):
                try:
                    os.unlink(os.path.join(root, name))
                    removed += 1
                except FileNotFoundError:
                    pass
    return removed


def _check(engine: str, jobs: int) -> None:
    if engine not in ("local", "ray"):
        raise BatchError(f"unknown engine {engine!r}: use local or ray")
    if jobs < 1:
        raise BatchError("jobs must be at least 1")


def _run_recorded(
    manifest_path: Path, outdir: Path, count: int, progress: bool | None, summary: Summary,
    render: Callable[[Callable[[FileJob, list[Record]], None]], None],
) -> None:
    """Run ``render``, recording each finished file in the manifest and on the progress bar (the
    PNGs under ``outdir`` are made durable before their records are)."""
    show = sys.stderr.isatty() if progress is None else progress
    with ManifestWriter(manifest_path, outputs=outdir) as writer, tqdm(
        total=count, unit="file", disable=not show, dynamic_ncols=True, desc="thumbs"
    ) as bar:
        render(_Recorder(writer, bar, summary, summary.engine))


@dataclass
class _Recorder:
    """Called once per finished file (in the parent): manifest records, counts, the progress bar."""

    writer: ManifestWriter
    bar: Any  # tqdm
    summary: Summary
    engine: str

    def __call__(self, job: FileJob, results: list[Record]) -> None:
        summary = self.summary
        for record in results:
            record.engine, record.time = self.engine, now()
            self.writer.append(record)
            if record.status == "ok":
                summary.succeeded += 1
            else:
                summary.failed += 1
                summary.failures.append(Failure(job.source, record.output, record.view, record.reason or ""))
        self.bar.update(1)
        if summary.failed:
            self.bar.set_postfix(failed=summary.failed, refresh=False)


def thumbnails(
    paths: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
    outdir: str | os.PathLike[str],
    scene: Scene | Mapping[str, Any] | None = None,
    jobs: int = 1,
    views: str | Sequence[str] = "iso",
    size: int | tuple[int, int] | None = None,
    shading: str | None = None,
    manifest: str | os.PathLike[str] | None = None,
    engine: str = "local",
    address: str | None = None,
    progress: bool | None = None,
    *,
    include: Sequence[str] = (),
    exclude: Sequence[str] = (),
    max_triangles: int = MAX_TRIANGLES,
    timeout: float = BATCH_FILE_TIMEOUT_S,
    backend: str | None = None,
    gpus_per_actor: float = 0.0,
    chunk_files: int = 8, from_list: str | os.PathLike[str] | None = None,
) -> Summary:
    """Render a thumbnail per view of every mesh file under ``paths`` into ``outdir``.

    Resumable: outputs whose manifest record matches (source sha256, scene digest, view) and
    whose PNG is complete are skipped. Failures are recorded and counted, never raised; user
    errors (bad view, missing source, colliding names) raise BatchError before anything runs.
    ``progress``: None shows a bar only when stderr is a terminal; ``from_list``: a file naming
    more sources, one a line (app/batch/listing.py)."""
    start = time.perf_counter()
    _check(engine, jobs)
    sources_given = [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)
    out = Path(outdir).absolute()
    base = base_scene(scene, size, shading)
    scenes = {view: view_scene(base, view) for view in parse_views(views)}
    # local workers start now, and compile their programs while the folders are walked and hashed
    local = LocalEngine(scenes, jobs, backend, max_triangles, timeout) if engine == "local" else None
    try:
        sources = discover(sources_given, include, exclude, skip=out.resolve()) + (
            listed_sources(from_list) if from_list is not None else [])
        manifest_path = Path(manifest).absolute() if manifest else out / MANIFEST_NAME
        summary = Summary(manifest=str(manifest_path), engine=engine)
        out.mkdir(parents=True, exist_ok=True)
        with _locked(out):
            remove_stale_temps(out)
            todo, current = plan(sources, scenes, out, read_records(manifest_path))
            summary.files, summary.skipped = len(sources), len(current)

            def render(on_result: Callable[[FileJob, list[Record]], None]) -> None:
                if local is not None:
                    local.run(todo, on_result)
                else:
                    run_ray(todo, scenes, on_result, jobs, address, backend, max_triangles, timeout,
                            gpus_per_actor, chunk_files)

            _run_recorded(manifest_path, out, len(todo), progress, summary, render)
    finally:
        if local is not None:
            local.stop()
    summary.elapsed = time.perf_counter() - start
    return summary
