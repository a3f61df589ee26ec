"""The storage layer (app/storage) on fsspec's ``memory://`` backend, in-process: locations and
options, bounded reads judged by ``info``, siblings from the object's own prefix under the
sibling rules, outputs written whole, the manifest as part objects, resuming planned the same
way as on disk; and the worker's remote reads ahead and writes in flight. (``memory://`` is one
process's memory: the engine's worker processes cannot share it, so whole runs are tested on the
S3 server, tests/batch/test_storage_s3.py.)"""

from __future__ import annotations

import hashlib
import pickle
import threading
import time
from pathlib import Path, PurePosixPath
from types import SimpleNamespace

import fsspec
import pytest
import trimesh

from app.batch.manifest import ManifestWriter, Record, read_records
from app.batch.plan import discover, plan, source_digest, view_scene
from app.batch.remote_io import WriteBehind, read_ahead
from app.common.errors import MeshError
from app.common.files import UnsafeOutput
from app.scene import Scene
from app.storage import Location, StorageError, parse_location, parse_options
from app.storage.io import gather_source, read_output, write_output
from app.storage.objects import ObjectMissing, ObjectUnreadable, read_object
from app.storage.part_log import PartLog
from tests.mesh.test_materials import TWO_MTL, TWO_OBJ

STL = trimesh.creation.icosphere(subdivisions=0).export(file_type="stl")


@pytest.fixture
def memory(request: pytest.FixtureRequest) -> str:
    """A fresh memory:// prefix for the test (removed after it)."""
    prefix = f"memory://facet-test/{request.node.name}"
    fs = fsspec.filesystem("memory")
    yield prefix
    if fs.exists(prefix):
        fs.rm(prefix, recursive=True)


def put(url: str, data: bytes | str) -> None:
    fsspec.filesystem("memory").pipe_file(url, data.encode() if isinstance(data, str) else data)


def test_locations_and_options_parse_or_name_what_is_wrong(tmp_path: Path) -> None:
    assert parse_location("s3://bucket/in/").url == "s3://bucket/in"
    assert parse_location(f"file://{tmp_path}/x").url == str(tmp_path / "x")
    assert parse_location("relative/dir").url == str(Path("relative/dir").absolute())
    assert parse_location("gs://b/p").scheme == "gs" and not parse_location("az://c/p").local
    with pytest.raises(StorageError, match="unsupported storage scheme 'http'"):
        parse_location("http://example.com/x.stl")
    with pytest.raises(StorageError, match="name a bucket"):
        parse_location("s3://")
    options = parse_options(["endpoint_url=http://127.0.0.1:9", "max_concurrency=4", "x=true"], anon=True)
    assert options == (("anon", True), ("endpoint_url", "http://127.0.0.1:9"), ("max_concurrency", 4),
                       ("x", True))
    with pytest.raises(StorageError, match="key=value"):
        parse_options(["novalue"])
    where = Location("s3://b/in/a/m.obj", options)
    assert pickle.loads(pickle.dumps(where)) == where  # travels to workers and Ray actors as it is
    assert where.parent().child("m.mtl").url == "s3://b/in/a/m.mtl" and where.name == "m.obj"


def test_objects_are_judged_by_info_before_a_bounded_read(memory: str) -> None:
    put(f"{memory}/a.stl", STL)
    assert read_object(Location(f"{memory}/a.stl"), len(STL)) == STL
    with pytest.raises(ObjectUnreadable, match=f"it has {len(STL)} bytes, more than the limit of 100"):
        read_object(Location(f"{memory}/a.stl"), 100)
    with pytest.raises(ObjectUnreadable, match="not a regular file"):
        read_object(Location(memory), 1 << 20)  # a prefix is not read
    with pytest.raises(ObjectMissing):
        read_object(Location(f"{memory}/none.stl"), 1 << 20)
    with pytest.raises(MeshError, match="cannot read the mesh file 'none.stl': there is no such object"):
        gather_source(Location(f"{memory}/none.stl"))


def test_siblings_come_from_the_objects_own_prefix_under_the_sibling_rules(memory: str) -> None:
    put(f"{memory}/m/two.obj", TWO_OBJ)
    put(f"{memory}/m/two.mtl", TWO_MTL)
    put(f"{memory}/up.mtl", TWO_MTL)  # one level up: named as '../up.mtl' it is never read
    data, siblings, notes = gather_source(Location(f"{memory}/m/two.obj"))
    assert data == TWO_OBJ.encode() and siblings == {"two.mtl": TWO_MTL.encode()} and notes == []
    for name in ("../up.mtl", f"{memory}/up.mtl", "/up.mtl"):
        put(f"{memory}/m/bad.obj", TWO_OBJ.replace("two.mtl", name))
        _, siblings, notes = gather_source(Location(f"{memory}/m/bad.obj"))
        assert siblings == {} and len(notes) == 1 and "is not read" in notes[0], name
    put(f"{memory}/g/pair.gltf", '{"asset": {"version": "2.0"}, "buffers": [{"uri": "pair.bin", '
        '"byteLength": 8}]}')
    with pytest.raises(MeshError, match="glTF buffer 0 .* not read: there is no such object"):
        gather_source(Location(f"{memory}/g/pair.gltf"))


def test_outputs_are_written_whole_and_stay_under_their_prefix(memory: str) -> None:
    out = Location(f"{memory}/out")
    write_output(out, "a/b.png", b"png")
    assert read_output(out, "a/b.png", 3) == b"png" and read_output(out, "a/b.png", 2) is None
    for rel in ("../escape.png", "a//b.png", "/abs.png", "a/./b.png"):
        with pytest.raises(UnsafeOutput):
            write_output(out, rel, b"x")
    assert not fsspec.filesystem("memory").exists(f"{memory}/escape.png")


def record(output: str, png: bytes = b"png", status: str = "ok") -> Record:
    return Record(source=f"memory://x/{output}", source_sha256="s", scene="c", view="iso", output=output,
                  status=status, png_bytes=len(png), png_sha256=hashlib.sha256(png).hexdigest())


def test_the_manifest_on_an_object_store_is_part_objects_compacted_at_the_end(memory: str) -> None:
    where = Location(f"{memory}/out/manifest.jsonl")
    with ManifestWriter(where, group_records=2) as writer:
        for name in ("a.png", "b.png", "c.png"):
            writer.append(record(name))
        writer.commit()  # the third record: a second part
        assert len(PartLog(where).part_names()) == 2
        assert sorted(read_records(where)) == ["a.png", "b.png", "c.png"]  # readable mid-run
    assert PartLog(where).part_names() == []  # compacted into the base object
    assert sorted(read_records(where)) == ["a.png", "b.png", "c.png"]
    log = PartLog(where)
    log.append(record("a.png", status="failed").model_dump_json().encode() + b"\n")
    fsspec.filesystem("memory").pipe_file(where.url, log.read())  # a compaction killed before its removals
    assert read_records(where)["a.png"].status == "failed"  # the lines taken twice, the last one wins
    log.compact()
    assert read_records(where)["a.png"].status == "failed" and len(read_records(where)) == 3


def test_resuming_is_planned_the_same_way_on_an_object_store(memory: str) -> None:
    for rel in ("in/a.stl", "in/sub/b.stl", "in/.hidden/c.stl", "in/skip/d.stl", "in/notes.txt"):
        put(f"{memory}/{rel}", STL)
    out = Location(f"{memory}/in/thumbs")  # inside the source: left out of the listing
    put(f"{out.url}/old.stl", STL)
    sources = discover([f"{memory}/in"], exclude=["skip"], skip=out)
    assert [str(s.rel) for s in sources] == ["a.stl", "sub/b.stl"]
    assert sources[0].path == f"{memory}/in/a.stl" and sources[0].rel == PurePosixPath("a.stl")
    scenes = {"iso": view_scene(Scene.model_validate({"output": {"width": 32, "height": 32}}), "iso")}
    jobs, current = plan(sources, scenes, out, {})
    assert [len(j.outputs) for j in jobs] == [1, 1] and current == []
    assert jobs[0].outputs[0].path == f"{out.url}/a.png" and jobs[0].location.url == sources[0].path
    done = jobs[0].outputs[0]
    write_output(out, done.rel, b"png-bytes")
    records = {"a.png": record("a.png", b"png-bytes").model_copy(
        update={"source_sha256": source_digest(sources[0]), "scene": done.scene})}
    jobs, current = plan(sources, scenes, out, records)
    assert [r.output for r in current] == ["a.png"] and [j.source for j in jobs] == [sources[1].path]
    write_output(out, done.rel, b"png-bytez")  # same size, other bytes: rendered again
    jobs, current = plan(sources, scenes, out, records)
    assert current == [] and len(jobs) == 2


def test_remote_writes_in_flight_report_a_job_only_once_its_puts_returned() -> None:
    written: list[str] = []
    sent: list[tuple[str, list[tuple[str, str]]]] = []
    gate = threading.Event()

    def write(output: SimpleNamespace, png: bytes) -> None:
        gate.wait(10)
        if output.rel == "bad.png":
            raise OSError(5, "the bucket said no")
        written.append(output.rel)

    def failed(result: SimpleNamespace, exc: BaseException) -> SimpleNamespace:
        return SimpleNamespace(output=result.output, status=f"failed: {exc}")

    writes = WriteBehind(write, lambda job, results: sent.append(
        (job, [(r.output.rel, r.status) for r in results])), failed, depth=2)
    outputs = [SimpleNamespace(outdir="s3://b/out", rel=name) for name in ("a.png", "bad.png")]
    for output in outputs:
        writes.store(output, b"png")
    writes.finish("job", [SimpleNamespace(output=o, status="ok") for o in outputs])
    time.sleep(0.2)
    assert sent == []  # its PUTs have not returned: no record may precede them
    gate.set()
    writes.close()
    assert written == ["a.png"]
    assert sent == [("job", [("a.png", "ok"), ("bad.png", "failed: [Errno 5] the bucket said no")])]


def test_remote_sources_are_read_ahead_in_order_and_errors_stay_with_their_job() -> None:
    jobs = [SimpleNamespace(source=f"s3://b/{i}.stl", index=i) for i in range(6)]
    jobs.insert(3, SimpleNamespace(source="/local/x.stl", index=99))

    def fetch(job: SimpleNamespace) -> int:
        time.sleep(0.05 if job.index % 2 else 0.0)  # finish out of order
        if job.index == 4:
            raise ValueError("unreadable")
        return job.index

    seen = []
    for job, fetched in read_ahead(iter(jobs), fetch, depth=3):
        try:
            seen.append(fetched())
            assert seen[-1] == job.index
        except ValueError:
            seen.append(-1)
    assert seen == [0, 1, 2, 99, 3, -1, 5]
