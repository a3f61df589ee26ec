"""FACET_MESH_STORE (docs/docker.md): two ``facet serve`` replicas on their own ports share one
store, a folder or a bucket on an S3-compatible server started here (moto's server mode,
tests/s3server.py): a mesh uploaded through one (with its MTL) renders by hash through the other
with the same ETag and pixels; a store object whose bytes do not hash to its name is a clean
500 with a message, the replica stays ready, and uploading the mesh again replaces it."""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import pytest

from app.mesh import content_digest
from app.storage import Location
from app.storage.io import write_output
from app.storage.mesh_store import CorruptStoreObject, MeshStore, StoredMesh
from tests.s3server import S3Server, s3_environment
from tests.server import Server
from tests.service.test_upload_siblings import FLAT, MTL, OBJ, _colours

BUCKET = "facet-store"


@pytest.fixture(scope="module")
def s3() -> Iterator[S3Server]:
    with S3Server() as server, s3_environment(server):
        server.make_bucket(BUCKET)
        yield server


def _replicas(store: str, env: dict[str, str]) -> tuple[Server, Server]:
    settings = {"FACET_WORKERS": "1", "FACET_MESH_STORE": store, **env}
    return Server(settings), Server(settings)


def _corrupt(store: str, digest: str, s3: S3Server) -> None:
    """Flip one byte of the mesh file's bytes in the stored object (its header stays valid)."""
    key = f"{digest[:2]}/{digest}.mesh"
    if store.startswith("s3://"):
        fs, path = s3.filesystem(), f"{store.removeprefix('s3://')}/{key}"
        blob = bytearray(fs.cat_file(path))
        blob[-len(MTL) - 5] ^= 0x20
        fs.pipe_file(path, bytes(blob))
    else:
        target = Path(store) / key
        blob = bytearray(target.read_bytes())
        blob[-len(MTL) - 5] ^= 0x20
        target.write_bytes(bytes(blob))


def _upload(client: httpx.Client, obj: bytes) -> httpx.Response:
    return client.post("/v1/meshes", files={"mesh": ("quad.obj", obj), "parts.mtl": ("parts.mtl", MTL)})


@pytest.mark.parametrize("backend", ["folder", "s3"])
def test_replicas_share_one_store(backend: str, s3: S3Server, tmp_path: Path) -> None:
    store = str(tmp_path / "store") if backend == "folder" else f"s3://{BUCKET}/{tmp_path.name}"
    digest = content_digest(OBJ, {"parts.mtl": MTL})
    first, second = _replicas(store, s3.env if backend == "s3" else {})
    with ThreadPoolExecutor(2) as starting:  # start both at once: each takes seconds on 2 cores
        list(starting.map(Server.start, (first, second)))
    try:
        with first.client() as one, second.client() as two:
            uploaded = _upload(one, OBJ)
            assert uploaded.status_code == 201 and uploaded.json()["hash"] == digest
            here = one.post("/v1/render", json={"mesh": digest, "scene": FLAT})
            there = two.post("/v1/render", json={"mesh": digest, "scene": FLAT})  # never uploaded to it
            assert here.status_code == there.status_code == 200, there.text
            assert here.headers["etag"] == there.headers["etag"] and there.headers["x-mesh-hash"] == digest
            assert _colours(there.content) >= {(255, 0, 0), (0, 0, 255)}  # the MTL came along
            assert here.content == there.content
            described = two.get(f"/v1/meshes/{digest}")  # parsed there from the store
            assert described.status_code == 200 and described.json()["hash"] == digest
            assert described.json()["bytes"] == len(OBJ) and len(described.json()["parts"]) == 2
            assert two.get(f"/v1/meshes/{'1' * 64}").status_code == 404
            unknown = two.post("/v1/render", json={"mesh": "0" * 64, "scene": FLAT})
            assert unknown.status_code == 404 and unknown.json()["field"] == "mesh"

            other = OBJ.replace(b"v 1 1 0", b"v 1 1.5 0")  # uploaded through one, cached there only
            other_digest = _upload(one, other).json()["hash"]
            _corrupt(store, other_digest, s3)
            for _ in range(2):  # the same clean answer each time: nothing cached, no worker lost
                bad = two.post("/v1/render", json={"mesh": other_digest, "scene": FLAT})
                assert bad.status_code == 500 and bad.json()["field"] == "mesh"
                assert "corrupt" in bad.json()["message"] and "upload the mesh again" in bad.json()["message"]
            assert two.get("/readyz").status_code == 200
            assert _upload(two, other).json()["hash"] == other_digest  # replaces the corrupt object
            healed = two.post("/v1/render", json={"mesh": other_digest, "scene": FLAT})
            cached = one.post("/v1/render", json={"mesh": other_digest, "scene": FLAT})
            assert healed.status_code == cached.status_code == 200
            assert healed.headers["etag"] == cached.headers["etag"] and healed.content == cached.content
    finally:
        first.stop()
        second.stop()


def test_the_store_verifies_what_it_reads(tmp_path: Path, s3: S3Server) -> None:
    for where in (Location(str(tmp_path / "store")), Location(f"s3://{BUCKET}/verify")):
        store = MeshStore(where, 1 << 20)
        mesh = StoredMesh(content_digest(OBJ, {"parts.mtl": MTL}), "quad", "obj", OBJ, {"parts.mtl": MTL})
        assert store.get(mesh.hash) is None and store.put(mesh) and not store.put(mesh)  # written once
        assert store.get(mesh.hash) == mesh
        forged = StoredMesh(mesh.hash, "quad", "obj", OBJ.replace(b"v 1 1 0", b"v 9 9 0"), mesh.siblings)
        fake = MeshStore(where, 1 << 20)
        for blob, reason in ((forged.encode(), "hash to"), (b"nonsense", "format line"),
                             (mesh.encode()[:-3], "do not add up"),
                             (mesh.encode().replace(b'"obj"', b'"exe"'), "not one Facet reads")):
            _write_raw(fake, mesh.hash, blob)
            with pytest.raises(CorruptStoreObject, match=reason):
                store.get(mesh.hash)
        assert store.put(mesh) and store.get(mesh.hash) == mesh  # a corrupt object is replaced


def _write_raw(store: MeshStore, digest: str, blob: bytes) -> None:
    write_output(store.location, store.key(digest), blob)
