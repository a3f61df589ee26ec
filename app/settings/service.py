"""The knobs of Facet read from the environment (pydantic-settings, prefix ``FACET_``): the
service's request limits, the render pool, the GL backend, caches, health, auth and logs."""

from __future__ import annotations

import os
from typing import Any, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from app.settings import (
    DEFAULT_COMPRESS_LEVEL,
    GL_ENV,
    MAX_JSON_BYTES,
    MAX_LIGHTS,
    MAX_SAMPLES,
    MAX_SHEET_TILES,
    GLSettings,
    MiB,
)

_GL = GLSettings()  # the GL defaults (sonames), written once in app/settings


def _default_workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="FACET_", extra="ignore", frozen=True)

    # -- limits on requests (JSON errors name the field at fault)
    max_body_bytes: int = Field(
        64 * MiB, ge=1024, description="request body limit, enforced on the stream (413)"
    )
    max_triangles: int = Field(2_000_000, ge=1, description="triangles per uploaded mesh (413)")
    max_pixels: int = Field(2048 * 2048, ge=1, description="width*height of one image or a whole sheet (422)")
    max_lights: int = Field(MAX_LIGHTS, ge=0, le=MAX_LIGHTS, description="lights per scene (422)")
    max_samples: int = Field(MAX_SAMPLES, ge=1, le=MAX_SAMPLES, description="MSAA samples (422)")
    max_sheet_tiles: int = Field(36, ge=1, le=MAX_SHEET_TILES, description="images per contact sheet (422)")
    max_json_bytes: int = Field(
        MAX_JSON_BYTES,
        ge=1024,
        description="a JSON body (Content-Type application/json) and a multipart scene/sheet part, "
        "enforced on the stream like max_body_bytes (413); the largest legal scene, 1024 point lights "
        "at full float precision, is 260 KB compact, 408 KB indented",
    )

    # -- the render pool
    workers: int = Field(default_factory=_default_workers, ge=1, le=64, description="render worker processes")
    queue_size: int = Field(32, ge=1, description="jobs waiting beyond those in flight; full -> 503")
    job_deadline_s: float = Field(30.0, gt=0, description="a render running longer is killed (504)")
    queue_timeout_s: float = Field(30.0, gt=0, description="a job waiting longer in the queue gets 503")
    worker_rss_limit_mb: float = Field(2048.0, gt=0, description="a worker above this RSS is killed/recycled")
    worker_max_renders: int = Field(1000, ge=1, description="a worker is recycled after this many renders")
    worker_start_timeout_s: float = Field(60.0, gt=0)
    worker_start_method: Literal["forkserver", "spawn"] = Field(
        "forkserver", description="forkserver: workers fork from a process that imported the renderer"
    )
    retry_crashed: bool = Field(
        True, description="retry a job once on a fresh worker when its worker crashed"
    )
    retry_after_s: int = Field(1, ge=0, description="Retry-After of a 503")
    shutdown_timeout_s: float = Field(
        30.0, ge=0, description="graceful shutdown: time to finish jobs in flight"
    )
    gl_backend: Literal["egl", "osmesa"] | None = Field(
        None, description="FACET_GL_BACKEND: force one GL backend (default: EGL, then OSMesa)"
    )
    libegl: str = Field(_GL.libegl, description="FACET_LIBEGL: the EGL library (soname)")
    libgl: str = Field(_GL.libgl, description="FACET_LIBGL: the GL library EGL's context loads (soname)")
    libosmesa: str = Field(_GL.libosmesa, description="FACET_LIBOSMESA: the OSMesa library (soname)")
    egl_device: int | None = Field(None, ge=0, description="FACET_EGL_DEVICE: EGL device index (GPU)")
    compress_level: int = Field(DEFAULT_COMPRESS_LEVEL, ge=0, le=9, description="PNG zlib level")

    # -- slow clients (a connection that holds the server without sending is cut off)
    header_timeout_s: float = Field(
        10.0, gt=0, description="the request line and headers must arrive within this (then closed)"
    )
    body_timeout_s: float = Field(
        60.0, gt=0, description="the whole request body must arrive within this (408, then closed)"
    )

    # -- the edge: what one client may hold (issue 19; SECURITY.md's limits table)
    send_timeout_s: float = Field(
        30.0, gt=0, description="a response the client does not take in for this long: connection dropped"
    )
    max_connections: int = Field(
        512, ge=1, description="open client connections; one more is answered 503 and closed at accept"
    )
    upload_budget_bytes: int = Field(
        256 * MiB, ge=1024, description="request body bytes in flight, all requests together (503 past it)"
    )
    list_uploads: bool | None = Field(
        None, description="GET /v1/meshes lists uploads (default: only when no token is set)"
    )

    # -- caches
    upload_cache_bytes: int = Field(256 * MiB, ge=0, description="server: uploaded mesh files kept by hash")
    worker_mesh_cache_bytes: int = Field(256 * MiB, ge=0, description="each worker: parsed meshes (LRU)")
    gpu_mesh_cache_bytes: int = Field(256 * MiB, ge=0, description="each worker: GPU mesh buffers (LRU)")
    cache_max_age_s: int = Field(3600, ge=0, description="Cache-Control max-age of rendered images")

    # -- the mesh store every replica shares (docs/docker.md); the upload cache is its local cache
    mesh_store: str | None = Field(
        None, description="FACET_MESH_STORE: a folder or fsspec URL (s3://, gs://, az://) where uploads "
        "are kept by content hash for every replica; unset: each replica keeps its own uploads"
    )
    mesh_store_options: dict[str, Any] = Field(
        default_factory=dict, description="FACET_MESH_STORE_OPTIONS: the store backend's options, a JSON "
        "object (e.g. {\"endpoint_url\": \"http://minio:9000\"}); credentials come from its standard chain"
    )

    # -- health, auth, logs
    readiness_interval_s: float = Field(10.0, gt=0, description="a probe image is rendered this often")
    api_token: SecretStr | None = Field(
        None, description="bearer token required on every endpoint but the public pages (SECURITY.md)"
    )
    access_log: bool = True

    @field_validator("gl_backend", "api_token", "egl_device", "list_uploads", "mesh_store", mode="before")
    @classmethod
    def _empty_is_unset(cls, value: object) -> object:
        return None if isinstance(value, str) and not value.strip() else value

    @field_validator("api_token", mode="after")
    @classmethod
    def _token_has_no_padding(cls, value: SecretStr | None) -> SecretStr | None:
        secret = value.get_secret_value() if value is not None else ""
        if secret != secret.strip():
            raise ValueError(
                "the token has leading or trailing whitespace (a quoting mistake?); every client "
                "would be locked out: set it without the surrounding spaces"
            )
        return value

    def uploads_listed(self) -> bool:
        """Whether GET /v1/meshes lists uploads: FACET_LIST_UPLOADS, else only without a token."""
        return self.list_uploads if self.list_uploads is not None else self.token() is None

    @property
    def readiness_max_age_s(self) -> float:
        """/readyz fails when no probe succeeded for this long."""
        return 3.0 * self.readiness_interval_s + self.job_deadline_s

    def token(self) -> str | None:
        value = self.api_token.get_secret_value() if self.api_token is not None else ""
        return value or None

    def gl(self) -> GLSettings:
        """The GL knobs alone (what ``app.gpu.context`` reads)."""
        return GLSettings(**{name: getattr(self, name) for name in GL_ENV})
