"""Test helper: an S3-compatible server (moto's server mode) in a subprocess on 127.0.0.1 on a
free port, and the environment that points the code under test at it through the standard
chain (``AWS_ENDPOINT_URL_S3``, fake ``AWS_*`` credentials): what s3fs's and Ray's own tests do.
Not an in-process mock: worker processes and ``facet serve`` replicas see the same server."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import s3fs

from tests.server import free_port

S3_ENV_KEYS = ("AWS_ENDPOINT_URL_S3", "AWS_ENDPOINT_URL", "AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY",
               "AWS_DEFAULT_REGION", "AWS_SESSION_TOKEN", "AWS_PROFILE", "AWS_CONFIG_FILE",
               "AWS_SHARED_CREDENTIALS_FILE", "AWS_EC2_METADATA_DISABLED")


class S3Server:
    """``with S3Server() as s3: s3.env`` -> the variables a client needs; ``s3.make_bucket(name)``."""

    def __init__(self, startup_timeout: float = 60.0):
        self.startup_timeout = startup_timeout
        self.port = 0
        self.proc: subprocess.Popen[bytes] | None = None
        self._log = tempfile.NamedTemporaryFile(prefix="moto-", suffix=".log", delete=False)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def env(self) -> dict[str, str]:
        """Only the standard chain: the endpoint, fake keys, a region; no ~/.aws, no instance role."""
        return {
            "AWS_ENDPOINT_URL_S3": self.url,
            "AWS_ACCESS_KEY_ID": "testing",
            "AWS_SECRET_ACCESS_KEY": "testing",
            "AWS_DEFAULT_REGION": "us-east-1",
            "AWS_CONFIG_FILE": os.devnull,
            "AWS_SHARED_CREDENTIALS_FILE": os.devnull,
            "AWS_EC2_METADATA_DISABLED": "true",
        }

    def start(self) -> S3Server:
        # fsspec keeps one filesystem per set of options; one made for an earlier server (another
        # port, read from the environment) must not be handed to the code under test
        s3fs.S3FileSystem.clear_instance_cache()
        for _ in range(3):
            self.port = free_port()
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(self.port)],
                stdout=self._log, stderr=self._log,
            )
            if self._wait_ready():
                return self
            self.stop()
        raise RuntimeError(f"moto server did not start: {Path(self._log.name).read_text()[-2000:]}")

    def _wait_ready(self) -> bool:
        end = time.monotonic() + self.startup_timeout
        while time.monotonic() < end:
            assert self.proc is not None
            if self.proc.poll() is not None:
                return False
            try:
                httpx.get(f"{self.url}/moto-api/", timeout=1.0)
                return True
            except httpx.TransportError:
                time.sleep(0.1)
        return False

    def filesystem(self) -> s3fs.S3FileSystem:
        """A client of this server (its own keys, no cached instance, no listing cache)."""
        return s3fs.S3FileSystem(key="testing", secret="testing", endpoint_url=self.url,
                                 skip_instance_cache=True, use_listings_cache=False)

    def make_bucket(self, name: str) -> None:
        self.filesystem().mkdir(name)

    def reset(self) -> None:
        """Remove every bucket and object (moto's reset endpoint)."""
        httpx.post(f"{self.url}/moto-api/reset", timeout=10.0).raise_for_status()

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()

    def __enter__(self) -> S3Server:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self._log.close()
        os.unlink(self._log.name)


@contextmanager
def s3_environment(server: S3Server) -> Iterator[None]:
    """os.environ pointed at ``server`` (and nothing else of the AWS chain) for the block."""
    saved = {key: os.environ.get(key) for key in S3_ENV_KEYS}
    for key in S3_ENV_KEYS:
        os.environ.pop(key, None)
    os.environ.update(server.env)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
