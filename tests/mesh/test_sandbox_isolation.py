"""The parser guard for real (issue 19 item 3, app/mesh/isolate.py, app/common/confine.py): a parse
runs in a forked child confined by no_new_privs, Landlock and seccomp before it sees the bytes, with
the audit hook as the second line; the parent believes nothing the child sends back.

Each probe runs as the ``work`` of ``run_isolated`` and reports what it saw in the returned mesh's
name (JSON), so the assertions run here, in the unconfined test process. Where this kernel lacks a
layer, the test of that layer asserts the logged reason instead (SECURITY.md)."""

from __future__ import annotations

import ctypes
import dataclasses
import errno
import json
import logging
import os
import pickle
import resource
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import trimesh

from app.common import confine
from app.mesh import FileMaterial, MeshError, MeshMaterials, load_mesh, mesh_from_arrays
from app.mesh.checked import checked_mesh
from app.mesh.isolate import ParseFailed, _decode, load_isolated, read_roots, run_isolated
from app.mesh.model import Mesh
from tests import textured_files
from tests.mesh.test_materials import TWO_MTL, TWO_OBJ
from tests.server import ROOT

TETRA = ([(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)], [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)])
LAYERS = confine.confine.__module__  # the module under test, named in skip reasons


def reporting(probe: Any) -> Any:
    """A ``work`` that runs ``probe`` in the child and returns its findings as the mesh's name."""

    def work() -> Mesh:
        return mesh_from_arrays(*TETRA, name=json.dumps(probe()))

    return work


def seen(probe: Any) -> tuple[dict[str, Any], Any]:
    mesh, parse = run_isolated(reporting(probe))
    return json.loads(mesh.name), parse


def _libc_open(path: bytes, flags: int = os.O_RDONLY) -> dict[str, Any]:
    libc = ctypes.CDLL(None, use_errno=True)
    fd = libc.open(path, flags, 0o600)
    return {"fd": fd, "errno": ctypes.get_errno()}


def _attempt(action: Any) -> str:
    try:
        action()
    except OSError as exc:
        return f"refused {exc.errno}"
    return "done"


def test_every_layer_is_applied_on_this_kernel():
    _, parse = seen(lambda: {})
    if parse.missing:  # then each missing layer is named with the kernel's reason, once, in the log
        pytest.skip(f"{LAYERS}: layers missing here: {parse.missing}")
    assert parse.applied == list(confine.LAYERS)


def _capabilities() -> list[int]:
    """capget(2) of this process: [effective, permitted, inheritable] of both 32-bit words."""
    header = ctypes.create_string_buffer(struct.pack("=Ii", 0x20080522, 0), 8)
    data = ctypes.create_string_buffer(24)
    assert ctypes.CDLL(None, use_errno=True).capget(header, data) == 0
    return list(struct.unpack("=6I", data.raw))


def test_the_parser_holds_no_capability_even_as_root():
    found, parse = seen(lambda: {"caps": _capabilities()})
    assert "capabilities" in parse.applied, parse.missing
    assert found["caps"] == [0] * 6
    if os.geteuid() == 0:
        assert any(_capabilities())  # root here has them: their absence above is the guard's


def test_a_ctypes_open_of_etc_hostname_fails_inside_the_guard():
    outside = _libc_open(b"/etc/hostname")
    assert outside["fd"] >= 0  # readable to this test, so a refusal below is the guard's
    os.close(outside["fd"])
    found, parse = seen(lambda: _libc_open(b"/etc/hostname"))
    if "landlock" not in parse.applied:
        assert "landlock" in parse.missing and parse.missing["landlock"]  # the fallback's reason
        return
    assert found["fd"] == -1 and found["errno"] == errno.EACCES


def test_listing_etc_and_reading_proc_fail_inside_the_guard():
    found, parse = seen(lambda: {
        "listdir": _attempt(lambda: os.listdir("/etc")),
        "environ": _libc_open(b"/proc/1/environ"),
    })
    assert found["listdir"].startswith("refused")  # the audit hook and Landlock both refuse it
    if "landlock" in parse.applied:
        assert found["environ"]["fd"] == -1


def test_code_and_shared_libraries_stay_readable_inside_the_guard():
    numpy_init = os.path.join(os.path.dirname(np.__file__), "__init__.py").encode()
    found, parse = seen(lambda: {"numpy": _libc_open(numpy_init), "roots": list(read_roots())})
    assert found["numpy"]["fd"] >= 0, parse  # a lazy import of a package still works
    assert any(root.startswith("/usr/lib") for root in found["roots"])


def test_no_socket_and_no_connection_to_loopback_inside_the_guard():
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(1)
        listener.settimeout(0.2)
        port = listener.getsockname()[1]
        libc_socket = ctypes.CDLL(None, use_errno=True).socket

        def probe() -> dict[str, Any]:
            return {
                "python": _attempt(lambda: socket.create_connection(("127.0.0.1", port), timeout=1)),
                "libc": [libc_socket(socket.AF_INET, socket.SOCK_STREAM, 0), ctypes.get_errno()],
            }

        found, parse = seen(probe)
        with pytest.raises(TimeoutError):
            listener.accept()  # nobody connected
    assert found["python"].startswith("refused")
    if "seccomp" in parse.applied:
        assert found["libc"] == [-1, errno.EPERM]


def test_no_file_can_be_created_inside_the_guard(tmp_path):
    target = tmp_path / "written"
    found, parse = seen(lambda: _libc_open(os.fsencode(target), os.O_WRONLY | os.O_CREAT))
    assert found["fd"] == -1 and not target.exists()


def test_the_audit_hook_is_the_second_line_and_reports_what_it_refused():
    _, parse = seen(lambda: _attempt(lambda: open("/etc/passwd", "rb")))
    assert ("open", "'/etc/passwd'") in parse.blocked


def test_a_parse_in_the_guard_gives_the_same_mesh_as_in_process():
    data = trimesh.creation.icosphere(3).export(file_type="stl")
    direct = load_mesh(data, "stl", "ball")
    isolated, parse = load_isolated(data, "stl", "ball")
    assert parse.blocked == []
    assert np.array_equal(direct.vertices, isolated.vertices)
    assert np.array_equal(direct.faces, isolated.faces)
    assert (isolated.content_hash, isolated.closed, isolated.radius) == (
        direct.content_hash, direct.closed, direct.radius)
    assert not isolated.vertices.flags.writeable


def test_a_parse_error_comes_back_as_the_same_mesh_error():
    with pytest.raises(MeshError) as direct:
        load_mesh(b"solid x\nfacet normal 0 0 1\nendsolid x\n", "stl")
    with pytest.raises(ParseFailed) as isolated:
        load_isolated(b"solid x\nfacet normal 0 0 1\nendsolid x\n", "stl")
    assert (isolated.value.message, isolated.value.status) == (direct.value.message, direct.value.status)


def test_a_parser_crash_costs_the_child_only():
    def crash() -> Mesh:
        ctypes.string_at(0)  # SIGSEGV
        raise AssertionError("not reached")

    with pytest.raises(MeshError, match="SIGSEGV") as info:
        run_isolated(crash)
    assert info.value.status == 422
    assert run_isolated(reporting(lambda: "alive"))[0].name == '"alive"'


def test_a_reply_naming_other_code_is_refused_unrun(tmp_path, caplog):
    marker = tmp_path / "ran"

    class Payload:
        def __reduce__(self) -> Any:
            return (os.system, (f"touch {marker}",))

    def work() -> Any:
        return Payload()

    with caplog.at_level(logging.ERROR, "facet.sandbox"), pytest.raises(MeshError, match="no usable"):
        run_isolated(work)
    assert not marker.exists()
    assert "system is not allowed" in caplog.text


def test_a_mesh_with_indices_outside_its_vertices_is_refused():
    good = mesh_from_arrays(*TETRA)
    assert checked_mesh(good).triangle_count == 4
    with pytest.raises(MeshError, match="vertex index 99"):
        checked_mesh(dataclasses.replace(good, faces=np.array([[0, 1, 99]], np.int64)))
    with pytest.raises(MeshError, match="not a float64"):
        checked_mesh(dataclasses.replace(good, vertices=good.faces))
    with pytest.raises(MeshError, match="face parts"):
        parts = MeshMaterials((FileMaterial("a"),), np.array([0, 0], np.int32))
        checked_mesh(dataclasses.replace(good, materials=parts))


def test_the_inherited_address_space_limit_cannot_be_lifted_inside_the_guard():
    def lift() -> dict[str, Any]:
        limits = resource.getrlimit(resource.RLIMIT_AS)  # reading it stays allowed
        try:
            resource.setrlimit(resource.RLIMIT_AS, limits)  # even setting it unchanged is refused
        except ValueError as exc:  # how CPython reports setrlimit's EPERM
            return {"set": str(exc)}
        return {"set": "done"}

    resource.setrlimit(resource.RLIMIT_AS, resource.getrlimit(resource.RLIMIT_AS))  # allowed here
    found, parse = seen(lift)
    if "seccomp" in parse.applied:
        assert found["set"] == "not allowed to raise maximum limit"


def test_a_mesh_with_materials_crosses_intact():
    data = TWO_OBJ.encode()
    direct = load_mesh(data, "obj", "two", siblings={"two.mtl": TWO_MTL.encode()})
    isolated, _ = load_isolated(data, "obj", "two", siblings={"two.mtl": TWO_MTL.encode()})
    assert direct.materials is not None and isolated.materials is not None
    assert isolated.materials.parts == direct.materials.parts
    assert np.array_equal(isolated.materials.face_parts, direct.materials.face_parts)
    assert isolated.describe() == direct.describe()


def test_a_textured_mesh_crosses_intact_and_a_forged_texture_digest_is_recomputed():
    four = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    data = textured_files.quad_glb(textured_files.image_bytes(four))
    direct = load_mesh(data, "glb", "quad")
    isolated, _ = load_isolated(data, "glb", "quad")
    assert direct.materials is not None and isolated.materials is not None
    assert isolated.materials.textured and direct.materials.textured
    assert np.array_equal(isolated.materials.corner_uvs, direct.materials.corner_uvs)
    ours, theirs = isolated.materials.textures[0], direct.materials.textures[0]
    assert ours is not None and theirs is not None
    assert (ours.data, ours.digest, ours.sampler) == (theirs.data, theirs.digest, theirs.sampler)
    assert isolated.content_hash == direct.content_hash
    forged = dataclasses.replace(theirs, digest="0" * 64)  # a child that lies about the texels' hash
    materials = dataclasses.replace(direct.materials, textures=(forged,))
    rebuilt = checked_mesh(dataclasses.replace(direct, materials=materials))
    assert rebuilt.materials is not None and rebuilt.materials.textures[0] is not None
    assert rebuilt.materials.textures[0].digest == theirs.digest


def test_what_the_child_reports_blocked_is_named_from_the_hooks_events_only():
    reply = ("ok", mesh_from_arrays(*TETRA), [], {}, [("x" * 5000, "detail"), ("open", "'/etc/passwd'")])
    _kind, _mesh, parse = _decode(pickle.dumps(reply))
    assert parse.blocked == [("other", "detail"), ("open", "'/etc/passwd'")]  # a bounded set of labels


HANGING_PARSE = """
import time
from app.mesh.isolate import run_isolated
print("ready", flush=True)
run_isolated(lambda: time.sleep(600))
"""


def children_of(pid: int) -> list[int]:
    found = []
    for task in os.listdir(f"/proc/{pid}/task"):
        found += [int(c) for c in Path(f"/proc/{pid}/task/{task}/children").read_text().split()]
    return found


def test_a_hanging_parse_dies_with_the_process_that_waits_for_it():
    # the render worker's deadline kills the worker; its parser child must not live on
    middle = subprocess.Popen([sys.executable, "-c", HANGING_PARSE], cwd=ROOT, stdout=subprocess.PIPE,
                              env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        assert middle.stdout is not None and middle.stdout.readline() == b"ready\n"
        end = time.monotonic() + 30
        while not (parsers := children_of(middle.pid)) and time.monotonic() < end:
            time.sleep(0.01)
        assert len(parsers) == 1
        middle.kill()
        middle.wait(10)
        end = time.monotonic() + 5
        while Path(f"/proc/{parsers[0]}").exists() and time.monotonic() < end:
            time.sleep(0.01)
        assert not Path(f"/proc/{parsers[0]}").exists()  # killed by PR_SET_PDEATHSIG, reaped by init
    finally:
        middle.kill()
        middle.wait(10)
