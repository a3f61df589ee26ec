"""Test helper: a real ``facet serve`` (uvicorn) in a subprocess on 127.0.0.1 on a free port,
and an httpx client for it. Used by tests/test_api.py and tests/test_pool.py."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def serve_env(overrides: dict[str, str] | None = None) -> dict[str, str]:
    """The test process's environment without FACET_* service settings, plus ``overrides``."""
    keep = {"FACET_GL_BACKEND", "FACET_LIBEGL", "FACET_LIBGL", "FACET_LIBOSMESA"}
    env = {k: v for k, v in os.environ.items() if not k.startswith("FACET_") or k in keep}
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return {**env, **(overrides or {})}


class Server:
    """``with Server({"FACET_WORKERS": "1"}) as server: server.client().get(...)``."""

    def __init__(self, env: dict[str, str] | None = None, startup_timeout: float = 90.0):
        self.env = serve_env(env)
        self.token = self.env.get("FACET_API_TOKEN")
        self.startup_timeout = startup_timeout
        self.proc: subprocess.Popen[bytes] | None = None
        self.port = 0
        self._log = tempfile.NamedTemporaryFile(prefix="facet-serve-", suffix=".log", delete=False)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def headers(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {self.token}"} if self.token else {}

    def client(self, auth: bool = True, **kwargs: Any) -> httpx.Client:
        return httpx.Client(
            base_url=self.url, headers=self.headers() if auth else {}, timeout=120.0, **kwargs
        )

    def log(self) -> str:
        return Path(self._log.name).read_text(errors="replace")

    def start(self) -> Server:
        for _ in range(3):  # the free port may be taken between the probe and the bind
            self.port = free_port()
            command = [
                sys.executable,
                "-m",
                "app.cli",
                "serve",
                "--host",
                "127.0.0.1",
                "--port",
                str(self.port),
            ]
            self.proc = subprocess.Popen(command, env=self.env, cwd=ROOT, stdout=self._log, stderr=self._log)
            if self._wait_ready():
                return self
            self.stop()
        raise RuntimeError(f"facet serve did not become ready; its log:\n{self.log()[-4000:]}")

    def _wait_ready(self) -> bool:
        end = time.monotonic() + self.startup_timeout
        with self.client() as client:
            while time.monotonic() < end:
                assert self.proc is not None
                if self.proc.poll() is not None:
                    return False
                try:
                    if client.get("/readyz", timeout=2.0).status_code == 200:
                        return True
                except httpx.TransportError:
                    pass
                time.sleep(0.1)
        return False

    def workers(self) -> list[dict[str, Any]]:
        with self.client() as client:
            return list(client.get("/readyz").json()["workers"])

    def stop(self, timeout: float = 60.0) -> int | None:
        """SIGTERM (uvicorn's graceful shutdown), then SIGKILL if it does not exit in time."""
        if self.proc is None:
            return None
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return self.proc.returncode

    def __enter__(self) -> Server:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self._log.close()
        os.unlink(self._log.name)
