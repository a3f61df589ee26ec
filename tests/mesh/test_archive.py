"""A .zip read like a folder (app/mesh/archive_folder.py) on Facet's one ZIP reader
(app/mesh/archive.py): the mesh entry and the files it names come out of the archive as they come
out of a folder (same siblings, same content hash); several meshes need an ``entry``; every
archive attack of the hostile corpus is refused with its status and reason; the bounds hold while
inflating, whatever the headers say."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.common.errors import MeshError
from app.mesh import content_digest, gather, load_mesh
from app.mesh.archive import SafeZip
from app.mesh.archive_folder import archive_mesh
from app.settings import ARCHIVE_MAX_TOTAL_BYTES
from tests.hostile.archives import ARCHIVES, LIED_SIZE, archive, lying_bomb
from tests.service.test_upload_siblings import MTL, OBJ, quad_gltf

PNG_1x1 = bytes.fromhex(  # a red 1x1 PNG: the texture map_Kd names (read once textures land)
    "89504e470d0a1a0a0000000d4948445200000001000000010802000000907753de0000000c4944415478da63f8cf"
    "c00000030101009c2d2a1a0000000049454e44ae426082")
TEXTURED_MTL = MTL.replace(b"newmtl blue\n", b"newmtl blue\nmap_Kd tex/red.png\n")


def model_files() -> dict[str, bytes]:
    """An OBJ quad in two parts (red, blue), its MTL and a texture the MTL names, by path."""
    return {"model/parts.obj": OBJ, "model/parts.mtl": TEXTURED_MTL, "model/tex/red.png": PNG_1x1}


def model_zip(extra: dict[str, bytes] | None = None) -> bytes:
    return archive(list({**model_files(), **(extra or {})}.items()))


def write_folder(root: Path, files: dict[str, bytes]) -> Path:
    for name, data in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(data)
    return root


def two_mesh_zip() -> bytes:
    gltf, data = quad_gltf("quad.bin")
    return model_zip({"q/quad.gltf": gltf, "q/quad.bin": data})


def test_a_zip_gives_the_same_mesh_and_hash_as_the_folder(tmp_path):
    folder = write_folder(tmp_path, model_files())
    data, siblings, _ = gather(folder / "model/parts.obj")
    from_zip = archive_mesh(model_zip())
    assert (from_zip.entry, from_zip.file_type, from_zip.data) == ("model/parts.obj", "obj", data)
    gathered = {"parts.mtl": TEXTURED_MTL, "tex/red.png": PNG_1x1}  # the texture the MTL names too
    assert from_zip.siblings == siblings == gathered
    zipped, unzipped = load_mesh(model_zip()), load_mesh(folder / "model/parts.obj")
    assert zipped.describe() == unzipped.describe()  # parts, colours, counts, name and hash
    assert zipped.describe()["hash"] == content_digest(OBJ, gathered)
    path = tmp_path / "model.zip"
    path.write_bytes(model_zip())
    assert load_mesh(path).describe() == unzipped.describe()


def test_a_gltf_with_its_bin_in_a_zip():
    gltf, data = quad_gltf("quad.bin")
    mesh = load_mesh(archive([("quad.gltf", gltf), ("quad.bin", data)]))
    assert [tuple(p["diffuse_color"]) for p in mesh.describe()["parts"]] == [(1, 0, 0), (0, 1, 0)]
    with pytest.raises(MeshError) as missing:
        load_mesh(archive([("quad.gltf", gltf)]))
    assert missing.value.status == 422 and "quad.bin" in missing.value.message


def test_several_meshes_need_an_entry():
    data = two_mesh_zip()
    with pytest.raises(MeshError) as caught:
        load_mesh(data)
    error = caught.value
    assert (error.status, error.field) == (422, "entry")
    assert "2 meshes" in error.message
    assert "'model/parts.obj'" in error.message and "'q/quad.gltf'" in error.message
    assert load_mesh(data, entry="q/quad.gltf").describe()["name"] == "quad"
    assert len(load_mesh(data, entry="model/parts.obj").describe()["parts"]) == 2
    with pytest.raises(MeshError) as unknown:
        load_mesh(data, entry="nope.obj")
    assert unknown.value.field == "entry" and "'q/quad.gltf'" in unknown.value.message


def test_no_mesh_hidden_entries_and_entry_on_a_plain_file():
    with pytest.raises(MeshError) as none:
        load_mesh(archive([("readme.txt", b"hi"), ("__MACOSX/._a.obj", OBJ), (".hidden/b.obj", OBJ)]))
    assert none.value.status == 422 and "no mesh file" in none.value.message
    only = archive([("__MACOSX/model/._parts.obj", b"\0\5\26\7"), ("model/parts.obj", OBJ)])
    assert archive_mesh(only).entry == "model/parts.obj"  # macOS resource forks are not meshes
    with pytest.raises(MeshError) as plain:
        load_mesh(OBJ, "obj", entry="a.obj")
    assert plain.value.field == "entry"


def test_a_missing_mtl_in_the_archive_is_a_note():
    mesh = load_mesh(archive([("model/parts.obj", OBJ)]))
    assert any("parts.mtl" in note for note in mesh.notes)


@pytest.mark.parametrize("name", sorted(ARCHIVES))
def test_every_archive_attack_is_refused(name):
    build, status, reason, _what = ARCHIVES[name]
    with pytest.raises(MeshError) as caught:
        load_mesh(build(), "zip")
    assert (caught.value.status, reason in caught.value.message) == (status, True), caught.value.message


def test_bounds_are_counted_while_inflating():
    entries = [("a.obj", OBJ * 1000), ("b.obj", OBJ * 1000)]
    data = archive(entries)
    with pytest.raises(MeshError) as declared:  # the headers declare 2000 OBJs in all
        SafeZip(data, "the archive", max_total=len(OBJ) * 1500)
    assert declared.value.status == 413 and "claims" in declared.value.message
    reader = SafeZip(data, "the archive", max_total=len(OBJ) * 2000)
    info = reader.entries["a.obj"]
    assert reader.read_bytes(info, len(OBJ) * 1000) == OBJ * 1000
    with pytest.raises(MeshError) as total:  # the second read of a.obj passes the archive's total
        reader.read_bytes(info, len(OBJ) * 1000)
        reader.read_bytes(info, len(OBJ) * 1000)
    assert total.value.status == 413 and "in all" in total.value.message
    with pytest.raises(MeshError) as cap:
        SafeZip(data, "the archive").read_bytes(info, 100)
    assert cap.value.status == 413 and "inflates past 100 bytes" in cap.value.message


def test_a_header_that_under_states_a_size_inflates_no_more_than_it_claims():
    """zipfile stops at the declared size and fails the CRC: at most LIED_SIZE bytes are inflated."""
    reader = SafeZip(lying_bomb(), "the archive")
    with pytest.raises(MeshError) as caught:
        reader.read_bytes(reader.entries["model.obj"], ARCHIVE_MAX_TOTAL_BYTES)
    assert caught.value.status == 422 and "CRC" in caught.value.message
    assert reader.inflated <= LIED_SIZE


def test_a_zip_is_sniffed_and_a_3mf_stays_a_3mf():
    assert load_mesh(model_zip()).describe()["name"] == "parts"  # bytes without a type
    with pytest.raises(MeshError) as caught:
        load_mesh(b"PK\x03\x04" + b"3dmodel" + b"\0" * 100)
    assert "3MF" in caught.value.message
