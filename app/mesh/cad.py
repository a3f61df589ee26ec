"""STEP, IGES and BREP files: prechecked here (app/mesh/cad_check.py), tessellated by OpenCascade
(app/mesh/cad_kernel.py, the ``facet[cad]`` extra) in a forked child under bounds, and read back
as a ``ParsedMesh`` with the normals OpenCascade computes and one part per (name, colour).

The child (``os.fork``, allowed to Facet's own code under the parser guard by
``sandbox.bounded_child``) closes every descriptor but stdio and its answer pipe, asks to die with
its parent, lowers its CPU-time limit to the bound
(``RLIMIT_CPU``: SIGXCPU, then SIGKILL) and its address space to what the forked process held plus
the memory bound (``RLIMIT_AS``), imports OpenCascade (first use: a plain render never loads it)
and answers on a pipe with a JSON header and raw arrays. The parent waits at most the wall bound,
then kills it. A bound reached is a 413 naming it, a crash a 422; the parent believes nothing it
reads: statuses, counts, sizes and indices are checked before a ``ParsedMesh`` is built.
Where a kernel filter forbids lowering limits (a confined parser process), the inherited limits
and the wall bound still hold.
"""

from __future__ import annotations

import ctypes
import importlib
import json
import math
import os
import resource
import select
import signal
import struct
import time
from typing import Any

import numpy as np

from app.common.errors import MeshError
from app.mesh import sandbox
from app.mesh.cad_check import SNIFF_BYTES, check_cad, sniff_cad
from app.mesh.parsed import FileMaterial, ParsedMesh
from app.settings import CAD_EXTRA, MAX_PARTS, MiB, cad_available, cad_bounds

KINDS = {"step": "step", "stp": "step", "iges": "iges", "igs": "iges", "brep": "brep"}
KERNEL = "app.mesh.cad_kernel"  # imported in the child only
MAX_HEADER = 4 * MiB  # the child's JSON header: part names and colours (MAX_PARTS of them)
_LENGTH = struct.Struct("<Q")
_PR_SET_PDEATHSIG = 1


def sniff(data: bytes) -> str | None:
    """"step", "iges" or "brep" where the file's first bytes say so, else None."""
    return sniff_cad(data[:SNIFF_BYTES])


def read_cad(data: bytes, ftype: str, max_triangles: int) -> ParsedMesh:
    """The triangles and parts of a STEP/IGES/BREP file (``ftype`` any of ``KINDS``); MeshError:
    415 without the extra, 413 past a bound (triangles, time, memory), 422 unreadable."""
    kind = KINDS[ftype]
    if not cad_available():
        raise MeshError(f"{kind.upper()} files need the CAD extra, which is not installed: {CAD_EXTRA}", 415)
    check_cad(data, kind)
    seconds, memory = cad_bounds()
    header, payload = _run_child(data, kind, max_triangles, seconds, memory)
    return _parsed(header, payload, max_triangles)


# ------------------------------------------------------------------------------------ the child


def _vm_bytes() -> int:
    """This process's address space now (/proc/self/statm, read under the guard's allow-list)."""
    statm = os.path.realpath("/proc/self/statm")
    with sandbox.guard(allow=(statm,)), open(statm, "rb") as f:
        return int(f.read().split()[0]) * resource.getpagesize()


def _confine(write_fd: int, seconds: float, memory: int) -> None:
    """The child's own limits; every descriptor but stdio and its answer pipe closed (a worker's
    pipes, sockets and GL device files are not OpenCascade's)."""
    os.closerange(3, write_fd)
    os.closerange(write_fd + 1, resource.getrlimit(resource.RLIMIT_NOFILE)[0])
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        ctypes.CDLL(None).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
        cpu = max(1, math.ceil(seconds))
        resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 1))
        limit = _vm_bytes() + memory
        hard = resource.getrlimit(resource.RLIMIT_AS)[1]
        resource.setrlimit(resource.RLIMIT_AS, (min(limit, hard) if hard >= 0 else limit, hard))
    except (OSError, ValueError, AttributeError):
        pass  # a filter that refuses rlimits: the inherited ones and the parent's wall bound hold


def _encode(result: dict[str, Any]) -> bytes:
    header = {"points": len(result["points"]), "faces": len(result["faces"]),
              "parts": [[name, color] for name, color in result["parts"]]}
    arrays = (np.ascontiguousarray(result["points"], "<f8"), np.ascontiguousarray(result["normals"], "<f8"),
              np.ascontiguousarray(result["faces"], "<i4"), np.ascontiguousarray(result["face_parts"], "<i4"))
    return _framed(header) + b"".join(a.tobytes() for a in arrays)


def _framed(header: dict[str, Any]) -> bytes:
    text = json.dumps(header).encode()
    return _LENGTH.pack(len(text)) + text


def _child(write_fd: int, data: bytes, kind: str, max_triangles: int, seconds: float, memory: int) -> None:
    try:
        _confine(write_fd, seconds, memory)
        reply = _encode(importlib.import_module(KERNEL).tessellate(data, kind, max_triangles))
    except MeshError as exc:
        reply = _framed({"error": exc.message, "status": exc.status})
    except MemoryError:
        reply = _framed({"error": f"the CAD model needs more than {memory // MiB} MiB to tessellate "
                                  "(FACET_CAD_MEMORY_MIB)", "status": 413})
    except BaseException as exc:  # OpenCascade's own exceptions on bad input
        reply = _framed({"error": f"OpenCascade could not read the {kind.upper()} file "
                                  f"({type(exc).__name__})", "status": 422})
    view = memoryview(reply)
    while view:
        view = view[os.write(write_fd, view[: 1 << 20]):]


def _run_child(data: bytes, kind: str, max_triangles: int, seconds: float, memory: int) -> tuple[dict, bytes]:
    read_fd, write_fd = os.pipe()
    with sandbox.bounded_child():
        pid = os.fork()
    if pid == 0:  # the child: never returns
        code = 1
        try:
            os.close(read_fd)
            _child(write_fd, data, kind, max_triangles, seconds, memory)
            code = 0
        finally:
            os._exit(code)
    os.close(write_fd)
    try:
        received, timed_out = _receive(read_fd, time.monotonic() + seconds, max_triangles)
    finally:  # the child has closed the pipe (it is exiting), or it is past the bound
        os.close(read_fd)
        _kill(pid)
        _, wait_status = os.waitpid(pid, 0)
    if timed_out:
        raise MeshError(f"the {kind.upper()} file took longer than {seconds:g} s to tessellate, the bound "
                        "(FACET_CAD_SECONDS)", 413)
    return _decode(received, wait_status, kind, seconds, memory)


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _receive(read_fd: int, deadline: float, max_triangles: int) -> tuple[bytes, bool]:
    """What the child wrote until it closed the pipe, and whether the deadline came first."""
    limit = MAX_HEADER + 8 + max_triangles * (3 * 4 + 4 + 3 * 3 * 8 * 2)  # at most 3 nodes per triangle
    chunks: list[bytes] = []
    size = 0
    while True:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([read_fd], [], [], left)[0]:
            return b"", True
        chunk = os.read(read_fd, 1 << 20)
        if not chunk:
            return b"".join(chunks), False
        size += len(chunk)
        if size > limit:
            raise MeshError("the CAD reader answered more data than its triangle bound allows")
        chunks.append(chunk)


def _decode(received: bytes, wait_status: int, kind: str, seconds: float, memory: int) -> tuple[dict, bytes]:
    if len(received) < _LENGTH.size:
        if os.WIFSIGNALED(wait_status) and os.WTERMSIG(wait_status) in (signal.SIGXCPU, signal.SIGKILL):
            raise MeshError(f"the {kind.upper()} file needed more than {seconds:g} s of CPU time to "
                            "tessellate, the bound (FACET_CAD_SECONDS)", 413)
        how = f"signal {os.WTERMSIG(wait_status)}" if os.WIFSIGNALED(wait_status) else "no answer"
        raise MeshError(f"OpenCascade failed on the {kind.upper()} file ({how}; it may need more than "
                        f"{memory // MiB} MiB, FACET_CAD_MEMORY_MIB)")
    (length,) = _LENGTH.unpack_from(received)
    if length > min(MAX_HEADER, len(received) - _LENGTH.size):
        raise MeshError("the CAD reader's answer is malformed")
    try:
        header = json.loads(received[_LENGTH.size: _LENGTH.size + length])
    except ValueError:
        raise MeshError("the CAD reader's answer is malformed") from None
    if not isinstance(header, dict):
        raise MeshError("the CAD reader's answer is malformed")
    if "error" in header:
        status = header.get("status")
        raise MeshError(str(header["error"])[:500], status if status in (413, 415, 422) else 422)
    return header, received[_LENGTH.size + length:]


def _parts(listed: Any) -> tuple[FileMaterial, ...]:
    if not isinstance(listed, list) or not 0 < len(listed) <= MAX_PARTS:
        raise MeshError(f"the CAD model has no parts or more than {MAX_PARTS}", 413)
    parts = []
    for name, color in listed:
        rgb = None if color is None else tuple(float(c) for c in color)
        if rgb is not None and (len(rgb) != 3 or not all(0.0 <= c <= 1.0 for c in rgb)):
            raise MeshError("the CAD reader's answer is malformed")
        parts.append(FileMaterial(str(name)[:200], diffuse_color=rgb))  # type: ignore[arg-type]
    return tuple(parts)


def _parsed(header: dict, payload: bytes, max_triangles: int) -> ParsedMesh:
    points, faces = header.get("points"), header.get("faces")
    if not (isinstance(points, int) and isinstance(faces, int) and 0 < faces <= max_triangles
            and 0 < points <= 3 * faces + 65_536):
        raise MeshError("the CAD reader's answer is malformed")
    sizes = [points * 24, points * 24, faces * 12, faces * 4]
    if len(payload) != sum(sizes):
        raise MeshError("the CAD reader's answer is malformed")
    offsets = np.cumsum([0, *sizes])
    v = np.frombuffer(payload, "<f8", points * 3, int(offsets[0])).reshape(-1, 3)
    n = np.frombuffer(payload, "<f8", points * 3, int(offsets[1])).reshape(-1, 3)
    f = np.frombuffer(payload, "<i4", faces * 3, int(offsets[2])).reshape(-1, 3).astype(np.int64)
    parts = _parts(header.get("parts"))
    index = np.frombuffer(payload, "<i4", faces, int(offsets[3]))
    if index.min() < 0 or index.max() >= len(parts):
        raise MeshError("the CAD reader's answer is malformed")
    usable = bool(np.isfinite(n).all() and (np.abs(n).sum(axis=1) > 0).all())
    return ParsedMesh(v, f, n if usable else None, parts, index.copy())
