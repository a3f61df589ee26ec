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
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from app.batch.manifest import Record, png_complete
from app.batch.views import BatchError, parse_views, view_label, view_scene  # noqa: F401 (the batch API)
from app.common.errors import MeshError
from app.image.encode import image_suffix
from app.mesh import content_digest
from app.mesh.archive_folder import mesh_entries, open_archive, read_archive_entry
from app.mesh.content_hash import mesh_file_digest
from app.mesh.siblings import open_mesh_file, read_mesh_file
from app.scene import Scene
from app.settings import ARCHIVE_FORMATS, FORMATS
from app.storage import Location, StorageOptions, is_url, parse_location
from app.storage.io import gather_source, list_prefix
from app.storage.objects import exists as exists_object

MESH_SUFFIXES = tuple(f".{kind}" for kind in (*FORMATS, *ARCHIVE_FORMATS))
@dataclass(frozen=True)
class Thumbnail:
    """One thumbnail to make."""

    view: str
    rel: str  # path relative to the output folder, POSIX separators: the manifest key
    path: str  # absolute target path or URL
    scene: str  # digest of the scene with this view applied
    outdir: str = ""  # the output folder or prefix: written under it only (app/storage/io.py)
    options: StorageOptions = ()  # the output's storage options (a remote outdir)


@dataclass(frozen=True)
class FileJob:
    """One source file and the thumbnails still to make from it (it is parsed once)."""

    index: int
    source: str  # an absolute path or a URL
    outputs: tuple[Thumbnail, ...]
    root: str | None = None  # the local folder it was found in: its real path must stay inside
    options: StorageOptions = ()  # the source's storage options (a remote source)
    listed_size: int | None = None  # a remote object's size by the listing (read without a HEAD)
    entry: str | None = None  # the mesh's name inside the (local) archive ``source``, if it is one

    @property
    def location(self) -> Location:
        return Location(self.source, self.options)

    @property
    def mesh_path(self) -> PurePosixPath:
        """The mesh file's name (an archive entry's name in the archive): its type and stem."""
        return PurePosixPath(self.entry if self.entry is not None else PurePosixPath(self.source).name)


@dataclass(frozen=True)
class Source:
    path: str  # an absolute local path or a URL
    rel: PurePosixPath  # relative to the folder (or prefix) it was found in (an archive entry: rel/entry)
    root: Path | None = None  # that local folder (walked); None for a file named directly or remote
    options: StorageOptions = ()  # the storage options of a remote source
    listed_size: int | None = None  # a remote object's size as listed
    entry: str | None = None  # the mesh's name inside the (local) archive ``path``

    @property
    def location(self) -> Location:
        return Location(str(self.path), self.options)


def archive_sources(source: Source) -> list[Source]:
    """A local ``.zip`` source as one source per mesh entry; unreadable or without meshes: itself
    (its job then fails with the archive's reason). Archives in object stores are not expanded."""
    if is_url(source.path) or Path(source.path).suffix.lower().lstrip(".") not in ARCHIVE_FORMATS:
        return [source]
    try:
        names = mesh_entries(open_archive(read_mesh_file(source.path, source.root)[1]))
    except MeshError:
        return [source]
    return [Source(source.path, source.rel / name, source.root, entry=name) for name in names] or [source]


def _matches(rel: PurePosixPath, patterns: Iterable[str]) -> bool:
    """A pattern with a '/' is matched against the relative path, one without against the name."""
    return any(fnmatch.fnmatch(str(rel) if "/" in p else rel.name, p) for p in patterns)


def _wanted(rel: PurePosixPath, include: Sequence[str], exclude: Sequence[str]) -> bool:
    """A file found by walking is taken: a mesh extension, not hidden, passing the filters."""
    if rel.name.startswith(".") or not rel.name.lower().endswith(MESH_SUFFIXES):
        return False
    return not (include and not _matches(rel, include)) and not _matches(rel, exclude)


def _discover_remote(top: Location, include: Sequence[str], exclude: Sequence[str],
                     skip: Location | None) -> list[Source]:
    """The objects under a remote prefix (hidden steps, excluded folders and ``skip`` left out);
    an object named directly is taken whatever its extension."""
    listed = list(list_prefix(top))
    if not listed:
        if not exists_object(top):
            raise BatchError(f"{top.url}: no such object or prefix")
        return [Source(top.url, PurePosixPath(top.name), None, top.options)]
    found: list[Source] = []
    for key, size in listed:
        rel, url = PurePosixPath(key), top.child(key).url
        if skip is not None and url.startswith(skip.url.rstrip("/") + "/"):
            continue
        if any(p.name.startswith(".") or _matches(p, exclude) for p in rel.parents if str(p) != "."):
            continue
        if _wanted(rel, include, exclude):
            found.append(Source(url, rel, None, top.options, size))
    return found


def discover(
    paths: Iterable[str | os.PathLike[str]],
    include: Sequence[str] = (),
    exclude: Sequence[str] = (),
    skip: Path | Location | None = None,
    options: StorageOptions = (),
) -> list[Source]:
    """Mesh files under ``paths`` (folders and remote prefixes are walked recursively, hidden
    entries and ``skip`` left out). Files named directly are taken whatever their extension; the
    filters apply to files found by walking. Each file appears once. ``options``: the storage
    options of the remote ones."""
    found: list[Source] = []
    seen: set[str] = set()

    def add(source: Source) -> None:
        key = source.path if is_url(source.path) else str(Path(source.path).resolve())
        if key not in seen:
            seen.add(key)
            found.append(source)

    for item in paths:
        if is_url(item):
            remote_skip = skip if isinstance(skip, Location) and not skip.local else None
            for source in _discover_remote(parse_location(item, options), include, exclude, remote_skip):
                add(source)
            continue
        local_skip = Path(skip.url).resolve() if isinstance(skip, Location) and skip.local else skip
        for source in _discover_local(Path(item), include, exclude, local_skip):
            add(source)
    return [entry for source in found for entry in archive_sources(source)]


def _discover_local(top: Path, include: Sequence[str], exclude: Sequence[str],
                    skip: Path | Location | None) -> Iterator[Source]:
    if not top.is_dir():  # a file named directly, whatever it is: reading it judges it
        if not os.path.lexists(top):
            raise BatchError(f"{top}: no such file or folder")
        yield Source(str(top.absolute()), PurePosixPath(top.name), None)
        return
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
            if _wanted(base / name, include, exclude):
                yield Source(str((Path(root) / name).absolute()), base / name, top.absolute())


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
    owner: dict[str, str] = {}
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
        if is_url(source.path) or Path(source.path).suffix.lower() in (".obj", ".gltf", ".glb", ".ply"):
            root = None if source.root is None else str(source.root)
            data, siblings, _ = gather_source(source.location, root)
            return content_digest(data, siblings)
        fd = open_mesh_file(source.path, source.root)  # content_digest(data), read in blocks
        try:
            size = os.fstat(fd).st_size
            return mesh_file_digest(size, iter(functools.partial(os.read, fd, 1 << 20), b""))
        finally:
            os.close(fd)
    except (OSError, MeshError, ValueError):  # StorageError is a ValueError too
        return ""


def plan(
    sources: Sequence[Source],
    scenes: dict[str, Scene],
    outdir: Path | Location,
    records: dict[str, Record],
) -> tuple[list[FileJob], list[Record]]:
    """The jobs still to do and the records of outputs that are up to date (skipped): same
    source content, same scene and view, PNG complete in ``outdir`` (a folder or a prefix)."""
    out = outdir if isinstance(outdir, Location) else Location(str(outdir))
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
                    if record.source_sha256 == source_hash and png_complete(out, rel, record):
                        current.append(record)
                        continue
            needed.append(Thumbnail(label, rel, out.child(rel).url, digests[view], out.url, out.options))
        if needed:
            root = None if source.root is None else str(source.root)
            jobs.append(FileJob(len(jobs), source.path, tuple(needed), root, source.options,
                                source.listed_size, source.entry))
    return jobs, current
