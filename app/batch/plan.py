"""What a batch has to do: find the mesh files, name their thumbnails, and leave out what the
manifest says is already done.

Output naming: a thumbnail mirrors its source's path relative to the folder given on the command
line (a file given directly sits at the top of the output folder). With one view it is
``<stem>.png`` (``.webp``, ``.avif``, ``.jpg``: the scene's ``output.format``); with several,
``<stem>.<view>.png`` (``iso``, ``front``, ``top``, ``side``,
``scene``, ``turn000``...). When two sources in one folder share a stem (``a.stl`` and ``a.obj``)
both keep their extension in the name (``a.stl.png``, ``a.obj.png``); any collision left after
that is an error, reported before anything is rendered.

Archives: a ``.zip`` is read like a folder (app/mesh/archive_folder.py); each mesh entry is a
source of its own, named ``archive.zip/entry`` (its path relative to the folder given, then the
entry's name in the archive), so its thumbnail is ``OUT/archive.zip/entry-stem.png`` (the entry's
folders kept, its extension dropped as for any source) and the manifest's ``output`` says so. An
archive that cannot be read, or holds no mesh, is one source whose job fails with the reason.
"""

from __future__ import annotations

import fnmatch
import functools
import os
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from app.batch.manifest import Record, png_complete
from app.common.errors import MeshError, UsageError
from app.image.encode import image_suffix
from app.mesh import content_digest, gather
from app.mesh.archive_folder import mesh_entries, open_archive, read_archive_entry
from app.mesh.content_hash import mesh_file_digest
from app.mesh.siblings import open_mesh_file, read_mesh_file
from app.scene import Scene
from app.scene.presets import ISO_AZIMUTH, ISO_ELEVATION
from app.settings import ARCHIVE_FORMATS, FORMATS

MESH_SUFFIXES = tuple(f".{kind}" for kind in (*FORMATS, *ARCHIVE_FORMATS))
VIEW_ANGLES: dict[str, tuple[float, float]] = {  # (azimuth, elevation) in degrees
    "iso": (ISO_AZIMUTH, ISO_ELEVATION),
    "front": (0.0, 0.0),
    "side": (90.0, 0.0),
    "top": (0.0, 90.0),
}
MAX_TURNTABLE = 360


class BatchError(UsageError):
    """A user error in a batch request (bad view, missing source, colliding outputs)."""


@dataclass(frozen=True)
class Thumbnail:
    """One thumbnail to make."""

    view: str
    rel: str  # path relative to the output folder, POSIX separators: the manifest key
    path: str  # absolute target path
    scene: str  # digest of the scene with this view applied
    outdir: str = ""  # the output folder: written under it only, through no link (app/common/files.py)


@dataclass(frozen=True)
class FileJob:
    """One source file and the thumbnails still to make from it (it is parsed once)."""

    index: int
    source: str
    outputs: tuple[Thumbnail, ...]
    root: str | None = None  # the folder it was found in: its real path must stay inside
    entry: str | None = None  # the mesh's name inside the archive ``source``, if it is one

    @property
    def mesh_path(self) -> PurePosixPath:
        """The mesh file's name (an archive entry's name in the archive): its type and stem."""
        return PurePosixPath(self.entry if self.entry is not None else Path(self.source).as_posix())


@dataclass(frozen=True)
class Source:
    path: Path
    rel: PurePosixPath  # relative to the folder it was found in (an archive entry: rel/entry)
    root: Path | None = None  # that folder (walked); None for a file named directly
    entry: str | None = None  # the mesh's name inside the archive ``path``


def archive_sources(source: Source) -> list[Source]:
    """A ``.zip`` source as one source per mesh entry; unreadable or without meshes: itself
    (its job then fails with the archive's reason)."""
    if source.path.suffix.lower().lstrip(".") not in ARCHIVE_FORMATS:
        return [source]
    try:
        names = mesh_entries(open_archive(read_mesh_file(source.path, source.root)[1]))
    except MeshError:
        return [source]
    return [Source(source.path, source.rel / name, source.root, name) for name in names] or [source]


def parse_views(spec: str | Sequence[str]) -> list[str]:
    """``"iso,front"``, ``["top", "turntable:8"]`` -> view ids in order, without duplicates
    (turntable views are ``turn000:8`` ... ``turn007:8``; ``view_label`` drops the ``:8``)."""
    items = [spec] if isinstance(spec, str) else list(spec)
    labels: list[str] = []
    for item in items:
        for word in (w.strip().lower() for w in item.split(",")):
            if not word:
                continue
            if word in VIEW_ANGLES or word == "scene":
                new = [word]
            elif word.startswith("turntable:"):
                count = word.partition(":")[2]
                if not count.isdigit() or not 1 <= int(count) <= MAX_TURNTABLE:
                    raise BatchError(f"view {word!r}: turntable:N needs 1 <= N <= {MAX_TURNTABLE}")
                if any(label.startswith("turn") for label in labels):
                    raise BatchError("give at most one turntable:N view")
                new = [f"turn{i:03d}:{count}" for i in range(int(count))]
            else:
                raise BatchError(f"unknown view {word!r}: use iso, front, top, side, scene or turntable:N")
            labels.extend(label for label in new if label not in labels)
    if not labels:
        raise BatchError("no views given")
    return labels


def view_label(view: str) -> str:
    """The name used in file names and the manifest: turntable views drop their ``:N``."""
    return view.partition(":")[0]


def view_scene(scene: Scene, view: str) -> Scene:
    """The scene seen from ``view``: the camera orbits to the view's angles (eye cleared); the
    rest of the camera (fov, zoom, projection, target) is the scene's. ``scene`` keeps it all."""
    if view == "scene":
        return scene
    if view.startswith("turn"):
        index, _, count = view[4:].partition(":")
        azimuth, elevation = 360.0 * int(index) / int(count), scene.camera.elevation
    else:
        azimuth, elevation = VIEW_ANGLES[view]
    camera = scene.camera.model_copy(update={"azimuth": azimuth, "elevation": elevation, "eye": None})
    return scene.model_copy(update={"camera": type(scene.camera).model_validate(camera.model_dump())})


def _matches(rel: PurePosixPath, patterns: Iterable[str]) -> bool:
    """A pattern with a '/' is matched against the relative path, one without against the name."""
    return any(fnmatch.fnmatch(str(rel) if "/" in p else rel.name, p) for p in patterns)


def discover(
    paths: Iterable[str | os.PathLike[str]],
    include: Sequence[str] = (),
    exclude: Sequence[str] = (),
    skip: Path | None = None,
) -> list[Source]:
    """Mesh files under ``paths`` (folders are walked recursively, hidden entries and ``skip``
    left out). Files named directly are taken whatever their extension; the filters apply to
    files found by walking. Each file appears once."""
    found: list[Source] = []
    seen: set[Path] = set()

    def add(path: Path, rel: PurePosixPath, root: Path | None) -> None:
        key = path.resolve()
        if key not in seen:
            seen.add(key)
            found.append(Source(path.absolute(), rel, root))

    for item in paths:
        top = Path(item)
        if not top.is_dir():  # a file named directly, whatever it is: reading it judges it
            if not os.path.lexists(top):
                raise BatchError(f"{item}: no such file or folder")
            add(top, PurePosixPath(top.name), None)
            continue
        for root, dirs, files in os.walk(top):
            base = PurePosixPath(Path(root).relative_to(top).as_posix())
            dirs[:] = sorted(
                d
                for d in dirs
                if not d.startswith(".")
                and not _matches(base / d, exclude)
                and (skip is None or (Path(root) / d).resolve() != skip)
            )
            for name in sorted(files):
                rel = base / name
                if name.startswith(".") or not name.lower().endswith(MESH_SUFFIXES):
                    continue
                if (include and not _matches(rel, include)) or _matches(rel, exclude):
                    continue
                add(Path(root) / name, rel, top.absolute())
    return [entry for source in found for entry in archive_sources(source)]


def name_outputs(
    sources: Sequence[Source], views: Sequence[str], suffix: str = ".png"
) -> list[dict[str, str]]:
    """For each source, view -> output path relative to the output folder; ``suffix``: the image
    format's extension."""
    stems = [str(s.rel.with_suffix("")) if s.rel.suffix else str(s.rel) for s in sources]
    count: defaultdict[str, int] = defaultdict(int)
    for stem in stems:
        count[stem] += 1
    names: list[dict[str, str]] = []
    owner: dict[str, Path] = {}
    for source, stem in zip(sources, stems, strict=True):
        base = str(source.rel) if count[stem] > 1 else stem
        outs = {v: f"{base}{suffix}" if len(views) == 1 else f"{base}.{view_label(v)}{suffix}" for v in views}
        for rel in outs.values():
            if rel in owner:
                raise BatchError(f"{owner[rel]} and {source.path} would both be written to {rel}; "
                                 "render them into separate output folders")
            owner[rel] = source.path
        names.append(outs)
    return names


def source_digest(source: Source) -> str:
    """What a record's ``source_sha256`` is: the content digest of the file and the siblings it
    names (an OBJ's MTL, a glTF's buffers), so editing an MTL re-renders its OBJ; "" if unreadable
    (or refused: read as the worker reads it, app/mesh/siblings.py)."""
    try:
        if source.entry is not None:
            found = read_archive_entry(source.path, source.root, source.entry)
            return content_digest(found.data, found.siblings)
        if source.path.suffix.lower() in (".obj", ".gltf", ".glb"):
            data, siblings, _ = gather(source.path, source.root)
            return content_digest(data, siblings)
        fd = open_mesh_file(source.path, source.root)  # content_digest(data), read in blocks
        try:
            size = os.fstat(fd).st_size
            return mesh_file_digest(size, iter(functools.partial(os.read, fd, 1 << 20), b""))
        finally:
            os.close(fd)
    except (OSError, MeshError, ValueError):
        return ""


def plan(
    sources: Sequence[Source],
    scenes: dict[str, Scene],
    outdir: Path,
    records: dict[str, Record],
) -> tuple[list[FileJob], list[Record]]:
    """The jobs still to do and the records of outputs that are up to date (skipped): same
    source content, same scene and view, PNG complete on disk."""
    digests = {view: s.digest() for view, s in scenes.items()}
    jobs: list[FileJob] = []
    current: list[Record] = []
    suffix = image_suffix(next(iter(scenes.values())).output.format)
    for source, outs in zip(sources, name_outputs(sources, list(scenes), suffix), strict=True):
        needed: list[Thumbnail] = []
        source_hash: str | None = None
        for view, rel in outs.items():
            label = view_label(view)
            record = records.get(rel)
            if record is not None and record.status == "ok" and record.view == label:
                if record.scene == digests[view]:
                    if source_hash is None:
                        source_hash = source_digest(source)
                    if record.source_sha256 == source_hash and png_complete(outdir / rel, record):
                        current.append(record)
                        continue
            needed.append(Thumbnail(label, rel, str(outdir / rel), digests[view], str(outdir)))
        if needed:
            root = None if source.root is None else str(source.root)
            jobs.append(FileJob(len(jobs), str(source.path), tuple(needed), root, source.entry))
    return jobs, current
