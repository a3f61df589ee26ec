"""Files a mesh names beside itself (issue 14 item 3, app/mesh/siblings.py): an OBJ's MTL and a glTF's
buffers are read from the mesh file's own folder by plain relative names only; hostile names are
ignored with a note (MTL) or refused with the reason (buffers) and never opened, as the sandbox's
audit hook shows; bytes get the same files as ``siblings``, or must be self-contained."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pytest

from app.mesh import MeshError, load_mesh, sandbox
from app.mesh.content_hash import content_digest
from app.mesh.references import mtllib_names, problem, uri_problem
from app.mesh.siblings import Unreadable, gather, open_inside, read_mesh_file
from tests.mesh.test_materials import TWO_MTL, TWO_OBJ, assert_red_and_blue, two_primitive_gltf

HOSTILE = ["../../etc/passwd", "/etc/passwd", "http://127.0.0.1:9/x.mtl", "file:///etc/passwd",
           "..\\..\\etc\\passwd", "C:\\secret.mtl", "~/.ssh/id_rsa", "a//b.mtl", "sub/../../x.mtl"]


@pytest.mark.parametrize("name", HOSTILE + ["", " ", "x\0y", "x\ny"])
def test_names_that_are_not_plain_relative_names_are_refused(name):
    assert problem(name) is not None


@pytest.mark.parametrize("name", ["two.mtl", "sub/two.mtl", "./two.mtl", "my model.mtl", "1:2.mtl"])
def test_plain_relative_names_are_allowed(name):
    assert problem(name) is None


def test_percent_encoded_uris_are_judged_decoded():
    assert uri_problem("%2e%2e/%2e%2e/etc/passwd") is not None and uri_problem("a%5cb") is not None
    assert uri_problem("my%20pair.bin") is None


def opened(guard: sandbox.Guard) -> list[str]:
    return [detail for event, detail in guard.violations if event == "open"]


def folder_with_secret(tmp_path: Path) -> tuple[Path, Path]:
    """tmp/mesh/ (the mesh's folder) and tmp/outside/secret.mtl, with mesh/link.mtl -> the secret."""
    (tmp_path / "outside").mkdir()
    secret = tmp_path / "outside" / "secret.mtl"
    secret.write_text(TWO_MTL)
    folder = tmp_path / "mesh"
    folder.mkdir()
    (folder / "link.mtl").symlink_to(secret)
    return folder, secret


@pytest.mark.parametrize("name", HOSTILE + ["link.mtl", "../outside/secret.mtl"])
def test_a_hostile_mtl_is_ignored_with_a_note_and_never_opened(tmp_path, name):
    folder, secret = folder_with_secret(tmp_path)
    obj = folder / "two.obj"
    obj.write_text(TWO_OBJ.replace("mtllib two.mtl", f"mtllib {name}"))
    with sandbox.guard(enforce=False) as seen:
        mesh = load_mesh(obj)
    assert mesh.materials is None and mesh.triangle_count == 3
    assert any("is not read" in note for note in mesh.notes), mesh.notes
    assert opened(seen) == [repr(str(obj))]  # the mesh itself, nothing else
    assert not [v for v in seen.violations if v[0] != "open"]  # no connection, no process
    assert str(secret) not in str(seen.violations)


def test_the_reasons_are_said(tmp_path):
    folder, _ = folder_with_secret(tmp_path)
    reasons = {"link.mtl": "leaves the mesh's folder", "../x.mtl": "climbs out", "/etc/passwd": "absolute",
               "http://h/x.mtl": "URL", "absent.mtl": "no such file"}
    for name, reason in reasons.items():
        (folder / "m.obj").write_text(TWO_OBJ.replace("two.mtl", name))
        data, found, warnings = gather(folder / "m.obj")
        assert found == {} and len(warnings) == 1 and reason in warnings[0], warnings
        assert reason in " ".join(load_mesh(folder / "m.obj").notes)


@pytest.mark.parametrize("uri", HOSTILE + ["link.bin", "absent.bin", "%2e%2e/outside/secret.bin"])
def test_a_hostile_buffer_is_refused_with_its_reason_and_never_opened(tmp_path, uri):
    folder, secret = folder_with_secret(tmp_path)
    document, binary = two_primitive_gltf()
    (tmp_path / "outside" / "secret.bin").write_bytes(binary)
    (folder / "link.bin").symlink_to(tmp_path / "outside" / "secret.bin")
    document["buffers"][0]["uri"] = uri
    path = folder / "pair.gltf"
    path.write_text(json.dumps(document))
    with sandbox.guard(enforce=False) as seen, pytest.raises(MeshError) as info:
        load_mesh(path)
    assert info.value.status == 422
    assert "glTF buffer 0 refers to an external file" in str(info.value) and "not read: " in str(info.value)
    assert opened(seen) == [repr(str(path))]
    assert "secret" not in str(seen.violations)


def test_siblings_in_sub_folders_and_links_inside_the_folder_are_read(tmp_path):
    document, binary = two_primitive_gltf()
    (tmp_path / "bin").mkdir()
    (tmp_path / "bin" / "my pair.bin").write_bytes(binary)
    (tmp_path / "alias.bin").symlink_to(tmp_path / "bin" / "my pair.bin")
    for uri in ("bin/my%20pair.bin", "alias.bin"):
        document["buffers"][0]["uri"] = uri
        (tmp_path / "pair.gltf").write_text(json.dumps(document))
        assert_red_and_blue(load_mesh(tmp_path / "pair.gltf"))
    (tmp_path / "my two.mtl").write_text(TWO_MTL)
    (tmp_path / "two.obj").write_text(TWO_OBJ.replace("two.mtl", "my two.mtl"))
    assert sorted(load_mesh(tmp_path / "two.obj").materials.names) == ["blue", "red"]


def test_a_fifo_is_not_read(tmp_path):
    os.mkfifo(tmp_path / "two.mtl")  # opening it would block without a writer
    (tmp_path / "two.obj").write_text(TWO_OBJ)
    mesh = load_mesh(tmp_path / "two.obj")
    assert mesh.materials is None and any("not a regular file" in n for n in mesh.notes)


def test_the_parsers_open_nothing_but_what_the_loader_read(tmp_path):
    (tmp_path / "two.obj").write_text(TWO_OBJ)
    (tmp_path / "two.mtl").write_text(TWO_MTL + "map_Kd texture.png\n")
    (tmp_path / "texture.png").write_bytes(b"\x89PNG")
    allowed = (tmp_path / "two.obj", tmp_path / "two.mtl", tmp_path / "texture.png")  # map_Kd: read too
    with sandbox.guard(allow=allowed) as seen:  # enforced
        mesh = load_mesh(tmp_path / "two.obj")
    assert seen.violations == [] and sorted(mesh.materials.names) == ["blue", "red"]
    assert any("'texture.png' is not used" in note for note in mesh.notes)  # 4 bytes: not a PNG


def test_gather_and_content_digest(tmp_path):
    (tmp_path / "two.obj").write_text(TWO_OBJ)
    (tmp_path / "two.mtl").write_text(TWO_MTL)
    data, found, warnings = gather(tmp_path / "two.obj")
    assert data == TWO_OBJ.encode() and found == {"two.mtl": TWO_MTL.encode()} and warnings == []
    digest = content_digest(data, found)
    assert digest == load_mesh(tmp_path / "two.obj").content_hash
    shipped = load_mesh(data, "obj", siblings=found, content_hash=digest)  # e.g. on a Ray worker
    assert sorted(shipped.materials.names) == ["blue", "red"] and shipped.content_hash == digest
    assert content_digest(data) == content_digest(data, {}) != hashlib.sha256(data).hexdigest()
    assert content_digest(data, {"a": b"bc"}) != content_digest(data, {"ab": b"c"})
    assert content_digest(data, {"a": b"1", "b": b"2"}) == content_digest(data, {"b": b"2", "a": b"1"})


def test_bytes_alone_stay_self_contained():
    with pytest.raises(MeshError) as info:  # an OBJ naming a file outside: refused, as before
        load_mesh(TWO_OBJ.replace("two.mtl", "/etc/passwd").encode(), "obj")
    assert info.value.status == 422 and "outside the upload" in str(info.value)
    mesh = load_mesh(TWO_OBJ.encode(), "obj")  # a plain name: not read, noted
    assert mesh.materials is None and any("given alone" in note for note in mesh.notes)
    document, binary = two_primitive_gltf()
    document["buffers"][0]["uri"] = "pair.bin"
    with pytest.raises(MeshError) as info:
        load_mesh(json.dumps(document).encode(), "gltf")
    assert "external file ('pair.bin')" in str(info.value) and "self-contained" in str(info.value)


def test_bytes_with_siblings():
    document, binary = two_primitive_gltf()
    document["buffers"][0]["uri"] = "pair.bin"
    text = json.dumps(document).encode()
    mesh = load_mesh(text, "gltf", siblings={"pair.bin": binary})
    assert_red_and_blue(mesh)
    assert mesh.content_hash == content_digest(text, {"pair.bin": binary})
    with pytest.raises(MeshError) as info:
        load_mesh(text, "gltf", siblings={"other.bin": binary})
    assert "'pair.bin'), which was not given" in str(info.value)
    document["buffers"][0]["uri"] = "../pair.bin"
    with pytest.raises(MeshError) as info:
        load_mesh(json.dumps(document).encode(), "gltf", siblings={"../pair.bin": binary})
    assert "climbs out" in str(info.value)
    obj = TWO_OBJ.replace("two.mtl", "../two.mtl").encode()
    mesh = load_mesh(obj, "obj", siblings={"../two.mtl": TWO_MTL.encode()})  # a bad name: noted, not read
    assert mesh.materials is None and any("climbs out" in note for note in mesh.notes)


def test_mtllib_names():
    data = b"mtllib a.mtl b.mtl\nmtllib a.mtl\n  mtllib   c d.mtl\n"
    assert mtllib_names(data) == ["a.mtl", "b.mtl", "c", "d.mtl"]
    assert mtllib_names(data, lambda name: name == "c d.mtl") == ["a.mtl", "b.mtl", "c d.mtl"]


# ------------------------------------------------ the mesh file itself, read like a sibling (issue 19)


def test_a_mesh_path_that_is_a_fifo_or_a_device_is_refused_at_once(tmp_path):
    os.mkfifo(tmp_path / "fifo.stl")  # read_bytes() blocked here until a writer came
    (tmp_path / "zero.stl").symlink_to("/dev/zero")  # read_bytes() read until MemoryError
    for name in ("fifo.stl", "zero.stl"):
        with pytest.raises(MeshError, match=f"'{name}': it is not a regular file"):
            load_mesh(tmp_path / name)


def test_a_mesh_over_the_size_limit_is_refused_before_it_is_read(tmp_path):
    (tmp_path / "big.stl").write_bytes(b"\0" * 1000)
    with pytest.raises(MeshError, match="1000 bytes, more than the limit of 999"):
        read_mesh_file(tmp_path / "big.stl", limit=999)
    real = os.path.realpath(tmp_path / "big.stl")
    assert read_mesh_file(tmp_path / "big.stl", limit=1000) == (real, b"\0" * 1000)


def test_a_mesh_link_out_of_the_root_is_refused_and_one_inside_is_followed(tmp_path):
    root, elsewhere = tmp_path / "root", tmp_path / "elsewhere"
    (root / "sub").mkdir(parents=True)
    elsewhere.mkdir()
    (elsewhere / "two.obj").write_text(TWO_OBJ)
    (root / "sub" / "two.obj").write_text(TWO_OBJ)
    (root / "sub" / "two.mtl").write_text(TWO_MTL)
    (root / "out.obj").symlink_to(elsewhere / "two.obj")
    (root / "in.obj").symlink_to(root / "sub" / "two.obj")
    with pytest.raises(MeshError, match="leaves the folder walked"):
        gather(root / "out.obj", root)
    data, found, warnings = gather(root / "in.obj", root)  # its MTL: the one beside the file it names
    assert data == TWO_OBJ.encode() and found == {"two.mtl": TWO_MTL.encode()} and warnings == []
    assert gather(root / "out.obj")[0] == TWO_OBJ.encode()  # no root: a link named directly is followed


def test_the_file_actually_opened_is_judged_not_only_the_path(tmp_path):
    """A folder swapped for a link between the check and the open: the opened fd's real path
    (/proc/self/fd) outside the root is refused even though the path given was never judged."""
    outside = tmp_path / "outside.stl"
    outside.write_bytes(b"solid x\nendsolid x\n")
    (tmp_path / "root").mkdir()
    with pytest.raises(Unreadable, match="left the folder while it was opened"):
        open_inside(str(tmp_path / "root"), str(outside), 1 << 20)
