"""What the endpoints of the HTTP API share: the settings, the render pool, the upload store (by
content hash), the built-ins' hashes, the request metrics; the limits checked before a render;
mesh resolution (a built-in name or an uploaded hash, never a path or URL); ETags and PNG answers."""

from __future__ import annotations

import asyncio
import hashlib
import json
import re
from dataclasses import dataclass, field
from typing import Any

from prometheus_client import CollectorRegistry, Counter, Histogram
from starlette.datastructures import UploadFile
from starlette.requests import Request
from starlette.responses import Response

from app import RENDERER_VERSION
from app.common.lru import ByteLRU
from app.mesh.load import SUPPORTED_FORMATS, builtin_info, load_builtin
from app.pool.messages import JobError, MeshRef
from app.pool.pool import RenderPool
from app.scene.contract import Scene
from app.service.errors import ApiError
from app.settings import Settings

HASH_RE = re.compile(r"[0-9a-f]{64}")
PNG = "image/png"


@dataclass
class Upload:
    data: bytes
    name: str
    file_type: str | None
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class ResolvedMesh:
    ref: MeshRef
    data: bytes | None = None
    fresh_upload: bool = False  # not yet in the upload store (stored once a worker parsed it)


def etag(*parts: str) -> str:
    """Strong validator: mesh hash, canonical scene(s), PNG settings and app.RENDERER_VERSION."""
    digest = hashlib.sha256("\n".join((*parts, RENDERER_VERSION)).encode()).hexdigest()
    return f'"{digest[:32]}"'


def if_none_match(request: Request, etag: str) -> bool:
    header = request.headers.get("if-none-match")
    if not header:
        return False
    tags = [t.strip().removeprefix("W/") for t in header.split(",")]
    return "*" in tags or etag in tags


class Service:
    """What the endpoints share: settings, the pool, the upload store, metrics."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.registry = CollectorRegistry()
        self.pool = RenderPool(settings, self.registry)
        self.uploads: ByteLRU[Upload] = ByteLRU(settings.upload_cache_bytes)
        self.builtins: dict[str, tuple[str, dict[str, Any]]] = {}
        self.requests = Counter(
            "facet_http_requests",
            "HTTP requests by route and status",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "facet_http_request_seconds", "HTTP request time by route", ["route"], registry=self.registry
        )
        self.body_bytes = Counter(
            "facet_http_body_bytes", "request body bytes the app received", registry=self.registry
        )
        self.bytes_read = Counter(  # counted by app.http_guard's protocol, when it serves
            "facet_http_bytes_read", "bytes read from client connections", registry=self.registry
        )
        self.connections_cut = Counter(
            "facet_http_connections_cut", "connections closed as too slow", ["reason"], registry=self.registry
        )

    def load_builtins(self) -> None:
        for item in builtin_info():
            self.builtins[item["name"]] = (load_builtin(item["name"]).content_hash, item)

    def check_limits(self, scene: Scene, prefix: str = "scene") -> None:
        s, out = self.settings, scene.output
        if out.width * out.height > s.max_pixels:
            raise ApiError(
                422,
                f"{prefix}.output: {out.width}x{out.height} is over the limit of {s.max_pixels} pixels",
                f"{prefix}.output.width",
            )
        if len(scene.lights) > s.max_lights:
            raise ApiError(
                422,
                f"{prefix}.lights: {len(scene.lights)} lights, the limit is {s.max_lights}",
                f"{prefix}.lights",
            )
        if out.samples > s.max_samples:
            raise ApiError(
                422,
                f"{prefix}.output.samples: {out.samples}, the limit is {s.max_samples}",
                f"{prefix}.output.samples",
            )

    def resolve(self, name: str, where: str = "mesh") -> ResolvedMesh:
        """A built-in name or the hash of an uploaded mesh; nothing else (no paths, no URLs)."""
        if name in self.builtins:
            digest, item = self.builtins[name]
            if item["triangles"] > self.settings.max_triangles:
                raise ApiError(
                    413,
                    f"{name} has {item['triangles']} triangles, over the limit of "
                    f"{self.settings.max_triangles}",
                    where,
                )
            return ResolvedMesh(MeshRef(digest, "builtin", name))
        upload = self.uploads.get(name) if HASH_RE.fullmatch(name) else None
        if upload is None:
            shown = json.dumps(name[:64])
            raise ApiError(
                404,
                f"unknown mesh {shown}: not a built-in ({', '.join(self.builtins)}) "
                "nor the hash of an uploaded mesh",
                where,
            )
        return ResolvedMesh(MeshRef(name, "upload", upload.name, upload.file_type), upload.data)

    async def upload(self, part: Any, file_type: str | None) -> ResolvedMesh:
        if not isinstance(part, UploadFile):
            raise ApiError(422, "mesh: expected a file part", "mesh")
        data = await part.read()
        if not data:
            raise ApiError(422, "mesh: the file is empty", "mesh")
        filename = (part.filename or "mesh").replace("\\", "/").rsplit("/", 1)[-1]
        stem, dot, ext = filename.rpartition(".")
        kind = (file_type or (ext if dot else "")).strip().lower().lstrip(".") or None
        if kind is not None and kind not in SUPPORTED_FORMATS:
            raise ApiError(
                415,
                f"mesh: unsupported format '{kind[:20]}'; supported: {', '.join(SUPPORTED_FORMATS)}",
                "mesh",
            )
        digest = await asyncio.to_thread(lambda: hashlib.sha256(data).hexdigest())
        name = re.sub(r"[^A-Za-z0-9._-]", "_", (stem if dot else filename))[:64] or "mesh"
        known = self.uploads.get(digest)
        if known is not None:
            return ResolvedMesh(MeshRef(digest, "upload", known.name, known.file_type), known.data)
        return ResolvedMesh(MeshRef(digest, "upload", name, kind), data, fresh_upload=True)

    async def run(
        self, request: Request, kind: str, payload: dict[str, Any], mesh: ResolvedMesh
    ) -> dict[str, Any]:
        try:
            request_id = getattr(request.state, "request_id", None)
            reply = await self.pool.submit(kind, payload, mesh.ref, mesh.data, request_id)
        except JobError as exc:
            raise ApiError(exc.status, exc.message, exc.field, exc.headers) from None
        if mesh.fresh_upload and mesh.data is not None:
            self.uploads.put(
                mesh.ref.hash,
                Upload(mesh.data, mesh.ref.name, mesh.ref.file_type, reply["mesh"]),
                len(mesh.data),
            )
        request.state.render_s = (reply.get("timings") or {}).get("total")
        return reply

    def not_modified(self, etag: str) -> Response:
        self.pool.metrics.cache_hits.labels("etag").inc()
        return Response(status_code=304, headers={"ETag": etag, "Cache-Control": self.cache_control()})

    def cache_control(self) -> str:
        return f"public, max-age={self.settings.cache_max_age_s}"

    def png(self, reply: dict[str, Any], etag: str) -> Response:
        total = float((reply.get("timings") or {}).get("total", 0.0))
        headers = {
            "ETag": etag,
            "Cache-Control": self.cache_control(),
            "X-Render-Time": f"{total:.4f}",
            "X-Shading": str(reply.get("shading")),
            "X-Variant": str(reply.get("variant")),
            "X-Samples": str(reply.get("samples")),
            "X-Mesh-Hash": str(reply["mesh"]["hash"]),
            "X-Retried": "1" if reply.get("retried") else "0",
        }
        return Response(reply["png"], media_type=PNG, headers=headers)
