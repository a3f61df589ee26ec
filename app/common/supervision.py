"""What every supervisor of render workers shares (the service's pool, app/pool/supervisor.py; the
batch's, app/batch/local_engine.py, which the Ray engine's actors run too): how a worker's death
is told, how long a start may take, and how many attempts a file or a batch gets."""

from __future__ import annotations

import signal

STARTUP_TIMEOUT_S = 120.0  # for a worker to import, create its GL context and say "ready"
MAX_STARTUP_DEATHS = 3  # workers dying while starting, in a row: no GL here, stop
# a file's attempts on a batch worker: once among others, once alone on a fresh worker; a file
# that kills (or outlasts) the worker it has to itself is recorded, never tried again this run
WORKER_ATTEMPTS = 2
ACTOR_ATTEMPTS = 3  # a Ray batch's attempts when its actor is lost (node gone, killed): then recorded


def exit_text(code: int | None) -> str:
    """A process's exit code in words: ``SIGSEGV``, ``signal 77``, ``exit status 3``."""
    if code is not None and code < 0:
        try:
            return signal.Signals(-code).name
        except ValueError:
            return f"signal {-code}"
    return f"exit status {code}"


def death_reason(code: int | None) -> str:
    """A failed record's reason for a file whose render worker died: ``the render worker died
    (signal SIGSEGV)``."""
    text = exit_text(code)
    return f"the render worker died ({'signal ' + text if text.startswith('SIG') else text})"
