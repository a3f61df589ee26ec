"""What a render worker process holds and may take: an environment without secrets, an address
space bound derived from the RSS ceiling, ``no_new_privs``.

Environment: a worker (and the fork server it comes from) is started from an allow-list of the
caller's variables (``WORKER_ENV_NAMES``, ``WORKER_ENV_PREFIXES``: paths, locale, the Python, GL,
Mesa, EGL, NVIDIA and thread-count knobs) plus the GL settings written out from ``Settings``;
everything else (``FACET_API_TOKEN``, cloud credentials, anything unknown) never reaches it, so
``/proc/<worker>/environ`` holds no secret. multiprocessing execs the fork server (and each
``spawn`` worker) with the calling process's environment, so ``worker_environment`` swaps
``os.environ`` for the allow-listed one around each start (microseconds: the fork server's check
that it runs, or the spawn's exec), under a lock, and restores it.

Memory: RLIMIT_AS = the RSS ceiling + ``address_space_headroom`` (twice the warm worker's virtual
excess, VmSize - VmRSS, at least 1 GiB: llvmpipe maps ~650 MB more than it touches on 2 cores),
so an allocation bomb fails at once with MemoryError (or ENOMEM in native code) instead of
waiting for the slot's 100 ms RSS poll, which stays.
"""

from __future__ import annotations

import os
import resource
import threading
from collections.abc import Iterator
from contextlib import contextmanager

from app.common import confine
from app.settings import GL_ENV, MiB
from app.settings.service import Settings

WORKER_ENV_NAMES = frozenset({
    "PATH", "HOME", "USER", "LOGNAME", "LANG", "LANGUAGE", "TZ", "TMPDIR", "TERM", "SHELL",
    "LD_LIBRARY_PATH", "VIRTUAL_ENV", "XDG_CACHE_HOME", "XDG_RUNTIME_DIR", "CUDA_VISIBLE_DEVICES",
    "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
    "COVERAGE_PROCESS_START",
})
WORKER_ENV_PREFIXES = (
    "LC_", "PYTHON", "LIBGL_", "MESA_", "GALLIUM_", "LP_", "EGL_", "__EGL_VENDOR_LIBRARY_", "__GLX_",
    "__GL_", "NVIDIA_",
)
MIN_HEADROOM = 1024 * MiB
_environ_lock = threading.Lock()


def allowed_name(name: str) -> bool:
    return name in WORKER_ENV_NAMES or name.startswith(WORKER_ENV_PREFIXES)


def worker_env(settings: Settings, environ: dict[str, str] | None = None) -> dict[str, str]:
    """The environment a worker starts with: the allow-listed variables of ``environ`` (default:
    this process's) and the GL settings (``FACET_GL_BACKEND`` & co.) from ``settings``."""
    source = dict(os.environ if environ is None else environ)
    env = {name: value for name, value in source.items() if allowed_name(name)}
    for field, name in GL_ENV.items():
        value = getattr(settings, field)
        if value is not None:
            env[name] = str(value)
    return env


@contextmanager
def worker_environment(settings: Settings) -> Iterator[None]:
    """While the block runs (a process exec), ``os.environ`` is ``worker_env(settings)``."""
    with _environ_lock:
        saved = dict(os.environ)
        wanted = worker_env(settings, saved)
        try:
            for name in [n for n in saved if n not in wanted]:
                del os.environ[name]
            os.environ.update(wanted)
            yield
        finally:
            for name in [n for n in os.environ if n not in saved]:
                del os.environ[name]
            os.environ.update(saved)


def _status_kib(field: str) -> int:
    with open("/proc/self/status") as handle:
        for line in handle:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def address_space_headroom() -> int:
    """Bytes of address space above the RSS ceiling: twice this process's virtual excess
    (VmSize - VmRSS, measured once warm), at least ``MIN_HEADROOM``."""
    try:
        excess = (_status_kib("VmSize") - _status_kib("VmRSS")) * 1024
    except (OSError, ValueError):
        excess = 0
    return max(MIN_HEADROOM, 2 * excess)


def limit_worker(rss_limit_mb: float) -> int:
    """Bound this (warm) worker's address space and set no_new_privs; returns the bound in bytes.
    Children it forks (the confined parsers) inherit both."""
    bound = int(rss_limit_mb * MiB) + address_space_headroom()
    _soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        bound = min(bound, hard)
    resource.setrlimit(resource.RLIMIT_AS, (bound, bound))
    confine.set_no_new_privs()
    return bound
