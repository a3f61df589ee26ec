"""The local batch engine from ``s3://bucket/in`` to ``s3://bucket/out`` on an S3-compatible
server started here (moto's server mode, a subprocess on 127.0.0.1: tests/s3server.py), pointed
at through the standard chain (``AWS_ENDPOINT_URL_S3``, fake keys): one record per input, the
corrupt and the incomplete ones failed, every other PNG byte-identical to the run of the same
files from disk; a run killed half-way and resumed renders nothing it had recorded."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import trimesh
from trimesh.exchange.gltf import export_gltf

from app.batch.manifest import read_records
from app.batch.runner import thumbnails
from app.cli.main import main
from app.storage import Location
from app.storage.objects import read_object
from tests.mesh.test_materials import TWO_MTL, TWO_OBJ, two_primitive_gltf
from tests.s3server import S3Server, s3_environment
from tests.server import ROOT, serve_env

BUCKET = "facet-batch"
SIZE = 64
FAILING = {"bad/truncated.stl", "bad/nobin/pair.gltf"}  # corrupt; its buffer file is missing


def _put(files: dict[str, bytes], rel: str, data: bytes | str) -> None:
    files[rel] = data.encode() if isinstance(data, str) else data


def mixed_tree() -> dict[str, bytes]:
    """35 meshes by relative path (STL, OBJ with and without their MTL, PLY, OFF, GLB, glTF with
    a .bin beside it), a corrupt STL, a glTF whose .bin is missing, and files that are no mesh."""
    files: dict[str, bytes] = {}
    for i in range(8):
        ico = trimesh.creation.icosphere(subdivisions=i % 3, radius=1.0 + 0.1 * i)
        _put(files, f"stl/ico{i}.stl", ico.export(file_type="stl"))
    for i in range(6):
        _put(files, f"obj/pair{i}/two.obj", TWO_OBJ)
        _put(files, f"obj/pair{i}/two.mtl", TWO_MTL.replace("Kd 1 0 0", f"Kd 1 {0.1 * i:.1f} 0"))
    _put(files, "obj/lost.obj", TWO_OBJ.replace("two.mtl", "lost.mtl"))
    for i in range(5):
        _put(files, f"ply/cone{i}.ply", trimesh.creation.cone(0.6, 1.0 + 0.2 * i, sections=8 + i).export(
            file_type="ply"))
    for i in range(4):
        _put(files, f"off/box{i}.off", trimesh.creation.box(extents=(1.0, 0.5 + 0.1 * i, 0.4)).export(
            file_type="off"))
        torus = trimesh.creation.torus(1.0, 0.3 + 0.05 * i, major_sections=12, minor_sections=6)
        _put(files, f"glb/torus{i}.glb", torus.export(file_type="glb"))
        document, binary = two_primitive_gltf()
        document["buffers"][0]["uri"] = "pair.bin"
        _put(files, f"gltf/g{i}/pair.gltf", json.dumps(document))
        _put(files, f"gltf/g{i}/pair.bin", binary)
    _put(files, "gltf/embedded.gltf", export_gltf(trimesh.Scene(trimesh.creation.icosphere(1)),
                                                  embed_buffers=True)["model.gltf"])
    stl = trimesh.creation.icosphere(subdivisions=1).export(file_type="stl")
    _put(files, "bad/truncated.stl", stl[: len(stl) // 2 + 13])
    document, _ = two_primitive_gltf()
    document["buffers"][0]["uri"] = "pair.bin"
    _put(files, "bad/nobin/pair.gltf", json.dumps(document))
    _put(files, "notes.txt", "not a mesh")
    _put(files, ".hidden/ico.stl", files["stl/ico0.stl"])
    return files


MESHES = sorted(rel for rel in mixed_tree() if rel.rsplit(".", 1)[-1] in ("stl", "obj", "ply", "off", "glb",
                "gltf") and not rel.startswith("."))


@pytest.fixture(scope="module")
def s3() -> Iterator[S3Server]:
    with S3Server() as server, s3_environment(server):
        server.make_bucket(BUCKET)
        yield server


@pytest.fixture(scope="module")
def tree(s3: S3Server, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tree on disk and, the same files, under s3://BUCKET/in."""
    root = tmp_path_factory.mktemp("tree") / "in"
    fs = s3.filesystem()
    for rel, data in mixed_tree().items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes(data)
        fs.pipe_file(f"{BUCKET}/in/{rel}", data)
    return root


def test_s3_in_s3_out_matches_the_run_from_disk(s3: S3Server, tree: Path, tmp_path: Path) -> None:
    assert len(MESHES) == 35  # 33 good, the corrupt one, the one missing its buffer
    local = thumbnails(tree, tmp_path / "out", jobs=2, size=SIZE)
    remote = thumbnails(f"s3://{BUCKET}/in", f"s3://{BUCKET}/out", jobs=2, size=SIZE)
    assert (remote.files, remote.succeeded, remote.failed) == (35, 33, 2)
    assert (local.files, local.succeeded, local.failed) == (35, 33, 2)
    records = read_records(Location(f"s3://{BUCKET}/out/manifest.jsonl"))
    by_source = {r.source.removeprefix(f"s3://{BUCKET}/in/"): r for r in records.values()}
    assert sorted(by_source) == MESHES  # exactly one record per input, each read from the server
    assert {rel for rel, r in by_source.items() if r.status == "failed"} == FAILING
    assert "buffer" in (by_source["bad/nobin/pair.gltf"].reason or "")
    assert any("lost.mtl" in note for note in by_source["obj/lost.obj"].notes)
    fs = s3.filesystem()
    written = sorted(p.removeprefix(f"{BUCKET}/out/") for p in fs.find(f"{BUCKET}/out"))
    on_disk = sorted(p.relative_to(tmp_path / "out").as_posix() for p in (tmp_path / "out").rglob("*.png"))
    assert written == sorted([*on_disk, "manifest.jsonl"])  # the parts were compacted away
    assert len(on_disk) == 33
    for rel in on_disk:  # the same bytes: one renderer, one encoder, the same inputs
        assert fs.cat_file(f"{BUCKET}/out/{rel}") == (tmp_path / "out" / rel).read_bytes(), rel


def test_a_killed_run_resumed_renders_nothing_it_recorded(s3: S3Server, tree: Path) -> None:
    out = f"s3://{BUCKET}/killed"
    views = ["--views", "iso,top"]
    command = [sys.executable, "-m", "app.cli", "thumbs", f"s3://{BUCKET}/in", "-o", out, "-j", "1",
               "--size", str(SIZE), "--no-progress", *views]
    proc = subprocess.Popen(command, env=serve_env(s3.env), cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    manifest = Location(f"{out}/manifest.jsonl")
    deadline = time.monotonic() + 120  # until a group with an ok record is written (bad/ comes first)
    while time.monotonic() < deadline and proc.poll() is None:
        if any(r.status == "ok" for r in read_records(manifest).values()):
            break
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()[1].decode()[-2000:]  # still running: kill it
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = read_records(manifest)
    done = {rel: r for rel, r in before.items() if r.status == "ok"}
    assert 0 < len(done) < 33 * 2  # it was killed part-way, after its first group of records
    summary = thumbnails(f"s3://{BUCKET}/in", out, views="iso,top", size=SIZE, jobs=2)
    assert summary.skipped == len(done)  # nothing recorded is rendered again
    assert summary.succeeded == 33 * 2 - len(done) and summary.failed == 2 * 2
    after = read_records(manifest)
    assert len(after) == 35 * 2
    assert all(after[rel].time == record.time for rel, record in done.items())


def test_endpoints_come_from_the_standard_chain_or_the_storage_options(
    s3: S3Server, tree: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("AWS_ENDPOINT_URL_S3")
    monkeypatch.setenv("AWS_ENDPOINT_URL", s3.url)  # the generic variable (botocore >= 1.31)
    fresh = (("skip_instance_cache", True),)
    found = read_object(Location(f"s3://{BUCKET}/in/stl/ico0.stl", fresh), 1 << 20)
    assert found == mixed_tree()["stl/ico0.stl"]
    monkeypatch.delenv("AWS_ENDPOINT_URL")  # no endpoint in the environment: the option gives it
    command = ["thumbs", f"s3://{BUCKET}/in", "-o", f"s3://{BUCKET}/cli", "--include", "stl/ico0.stl",
               "--size", "32", "--no-progress", "--storage-option", f"endpoint_url={s3.url}"]
    assert main(command) == 0
    assert s3.filesystem().cat_file(f"{BUCKET}/cli/stl/ico0.png").startswith(b"\x89PNG")
    assert main([*command[:-2], "--storage-option", "endpoint_url"]) == 2  # key=value, or a usage error
