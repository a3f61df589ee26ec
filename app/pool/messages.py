"""What a render job is, as the event loop, the pool's slot threads and the workers see it: the mesh
it names, the job itself (resolved through an asyncio future) and the error that ends it."""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class MeshRef:
    """Which mesh a job renders: a built-in by name, or an uploaded file by its sha256."""

    hash: str
    kind: str  # "builtin" | "upload"
    name: str
    file_type: str | None = None


class JobError(Exception):
    """A job that did not produce an image: HTTP status, one-line message, the field at fault."""

    def __init__(
        self, status: int, message: str, field: str | None = None, headers: dict[str, str] | None = None
    ):
        super().__init__(message)
        self.status, self.message, self.field = status, message, field
        self.headers = headers or {}


@dataclass
class Job:
    kind: str  # "render" | "sheet" | "parse" | "probe": the worker's handler
    payload: dict[str, Any]
    mesh: MeshRef | None
    data: bytes | None  # an uploaded file's bytes (sent to a worker that has not seen its hash)
    future: asyncio.Future
    loop: asyncio.AbstractEventLoop
    request_id: str | None = None  # shown in /readyz while a worker renders it
    enqueued: float = field(default_factory=time.monotonic)

    def resolve(self, result: dict[str, Any] | JobError) -> None:
        """From any thread: hand the result to the waiting coroutine."""

        def deliver() -> None:
            if self.future.done():
                return
            if isinstance(result, JobError):
                self.future.set_exception(result)
            else:
                self.future.set_result(result)

        self.loop.call_soon_threadsafe(deliver)
