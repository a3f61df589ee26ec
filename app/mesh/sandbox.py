"""A guard for parsing untrusted bytes: while ``guard()`` is active on a thread, an audit hook
(PEP 578) refuses opening files, network connections and name lookups, and starting processes.

Mesh files reach the parsers as bytes, so a parser has no reason to open anything; the guard turns
a parser that would follow a reference (an OBJ ``mtllib``, a glTF ``uri``, a bug in a dependency)
into a ``PermissionError`` (a 422 for the user) and a recorded violation, instead of a read of
``/etc/passwd`` or a request to an internal address. Opening read-only files under the interpreter's
and the installed packages' directories stays allowed (a lazy import), as do ``allow``ed paths.
"""

from __future__ import annotations

import os
import sys
import sysconfig
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

NETWORK_EVENTS = frozenset({
    "socket.connect", "socket.bind", "socket.getaddrinfo", "socket.gethostbyname",
    "socket.gethostbyaddr", "socket.sendto", "socket.sendmsg", "urllib.Request", "http.client.connect",
})
PROCESS_EVENTS = frozenset(
    {"subprocess.Popen", "os.system", "os.exec", "os.posix_spawn", "os.spawn", "os.fork", "os.forkpty"}
)
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND


@dataclass
class Guard:
    """What one guarded block attempted: ``violations`` lists (event, detail) pairs."""

    allow: frozenset[str]
    enforce: bool
    violations: list[tuple[str, str]] = field(default_factory=list)


_local = threading.local()
_install_lock = threading.Lock()
_installed = False


def _code_roots() -> tuple[str, ...]:
    paths = sysconfig.get_paths()
    package = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))  # app/
    roots = {sys.prefix, sys.base_prefix, sys.exec_prefix, package}
    roots.update(paths[k] for k in ("stdlib", "platstdlib", "purelib", "platlib") if k in paths)
    return tuple(sorted(os.path.realpath(r) + os.sep for r in roots))


_ROOTS = _code_roots()


def _open_allowed(guard: Guard, path: object, mode: object, flags: object) -> bool:
    if isinstance(path, int):
        return True  # an already open descriptor (os.fdopen)
    if not isinstance(path, (str, bytes, os.PathLike)):
        return False
    real = os.path.realpath(os.fsdecode(path))
    if real in guard.allow:
        return True
    writing = (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
        isinstance(flags, int) and flags & _WRITE_FLAGS
    )
    return not writing and real.startswith(_ROOTS)


def _hook(event: str, args: tuple[object, ...]) -> None:
    guard: Guard | None = getattr(_local, "guard", None)
    if guard is None:
        return
    if event == "open":
        path, mode, flags = (tuple(args) + (None, None, None))[:3]
        if _open_allowed(guard, path, mode, flags):
            return
        detail = repr(path)[:200]
    elif event == "os.fork" and getattr(_local, "bounded_child", False):
        return  # Facet's own bounded child (``bounded_child``), not the parser's doing
    elif event in NETWORK_EVENTS or event in PROCESS_EVENTS:
        detail = repr(args)[:200]
    else:
        return
    guard.violations.append((event, detail))
    if guard.enforce:
        raise PermissionError(f"{event} is not allowed while parsing untrusted input ({detail})")


def install() -> None:
    """Add the audit hook to this process (once; hooks cannot be removed)."""
    global _installed
    with _install_lock:
        if not _installed:
            sys.addaudithook(_hook)
            _installed = True


@contextmanager
def guard(allow: tuple[str | os.PathLike[str], ...] = (), enforce: bool = True) -> Iterator[Guard]:
    """Guard the current thread for the block; the yielded Guard lists what was attempted."""
    install()
    active = Guard(frozenset(os.path.realpath(os.fspath(p)) for p in allow), enforce)
    previous = getattr(_local, "guard", None)
    _local.guard = active
    try:
        yield active
    finally:
        _local.guard = previous


@contextmanager
def bounded_child() -> Iterator[None]:
    """Let Facet's own code fork on this thread for the block, guard or no guard: the CAD reader
    runs OpenCascade in a forked child under CPU, wall-time and memory bounds (app/mesh/cad.py).
    Only ``os.fork``: starting programs (exec, spawn, Popen) stays refused."""
    previous = getattr(_local, "bounded_child", False)
    _local.bounded_child = True
    try:
        yield
    finally:
        _local.bounded_child = previous
