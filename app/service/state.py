"""What the endpoints of the HTTP API share: the settings, the render pool, the upload cache (by
content hash) and the mesh store behind it, the built-ins' hashes, the request metrics; the
limits checked before a render; mesh resolution (a built-in name or an uploaded hash, never a path
or URL); ETags and PNG answers.

With ``FACET_MESH_STORE`` set, every upload a worker parsed is written once to the store (by its
content hash, with its siblings: app/storage/mesh_store.py) before the request is answered, and a
hash this replica has not cached is read from the store, verified, parsed by a worker and cached;
the upload cache is then the store's bounded local cache. Without it, uploads live in the cache
alone (a hash uploaded to another replica is unknown here)."""

from __future__ import annotations

import asyncio
import json
import re
from dataclasses import dataclass
from typing import Any
from urllib.parse import quote

from prometheus_client import CollectorRegistry, Counter, Histogram
from starlette.datastructures import UploadFile
from starlette.requests import Request
from starlette.responses import Response

from app.common.errors import FacetError
from app.common.lru import ByteLRU
from app.image.encode import MEDIA_TYPES
from app.mesh import builtin_info, content_digest, load_builtin
from app.mesh.content_hash import etag_digest
from app.pool import Image, MeshInfo, MeshRef, RenderPool, Reply, Work
from app.scene import Scene
from app.settings import FORMATS, RENDERER_VERSION
from app.settings.service import Settings
from app.storage import StorageError, parse_location
from app.storage.mesh_store import CorruptStoreObject, MeshStore, StoredMesh

HASH_RE = re.compile(r"[0-9a-f]{64}")
PNG = "image/png"
MAX_NOTES_HEADER = 1000  # characters of X-Mesh-Notes (escaped); the whole list is in GET /v1/meshes/{hash}
_HEADER_SAFE = frozenset(chr(c) for c in range(0x20, 0x7F)) - {"%"}


def header_text(text: str, limit: int) -> str:
    """``text`` as a header value that cannot break: its UTF-8 percent-encoded (RFC 3986 style)
    except printable ASCII, ``%`` itself encoded, so ``urllib.parse.unquote`` (JavaScript's
    ``decodeURIComponent``) gives the text back exactly; control characters (CR, LF) and names such
    as ``€vil`` are ``%0D``, ``%E2%82%ACvil``. Cut at ``limit`` characters, never inside a ``%XX``
    or a character's bytes."""
    out: list[str] = []
    size = 0
    for char in text:
        piece = char if char in _HEADER_SAFE else quote(char, safe="", errors="surrogatepass")
        if size + len(piece) > limit:
            break
        out.append(piece)
        size += len(piece)
    return "".join(out)


@dataclass
class Upload:
    data: bytes
    name: str
    file_type: str | None
    info: MeshInfo
    siblings: dict[str, bytes] | None = None  # the extra files it came with

    @property
    def nbytes(self) -> int:
        return len(self.data) + sum(len(v) for v in (self.siblings or {}).values())


@dataclass
class ResolvedMesh:
    ref: MeshRef
    data: bytes | None = None
    fresh_upload: bool = False  # not yet in the upload cache (cached once a worker parsed it)
    siblings: dict[str, bytes] | None = None  # the upload's extra files, by the names the mesh uses
    in_store: bool = False  # a hash not cached here: read from the mesh store before the render
    from_store: bool = False  # read from the mesh store (not written back to it)


def upload_name(text: str) -> str:
    """An upload's display name: its file name's stem, safe characters only (never a path)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", text)[:64] or "mesh"


def mesh_store(settings: Settings) -> MeshStore | None:
    """The store of ``FACET_MESH_STORE`` (objects up to the body limit), None when unset."""
    if not settings.mesh_store:
        return None
    options = tuple(sorted(settings.mesh_store_options.items()))
    return MeshStore(parse_location(settings.mesh_store, options), settings.max_body_bytes)


def etag(*parts: str) -> str:
    """Strong validator: mesh hash, canonical scene(s), PNG settings and app.RENDERER_VERSION, each
    a length-prefixed field of one framed hash (app/mesh/content_hash.py)."""
    digest = etag_digest((*parts, RENDERER_VERSION))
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
        self.store = mesh_store(settings)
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
            raise FacetError(
                f"{prefix}.output: {out.width}x{out.height} is over the limit of {s.max_pixels} pixels",
                422,
                f"{prefix}.output.width",
            )
        if len(scene.lights) > s.max_lights:
            raise FacetError(
                f"{prefix}.lights: {len(scene.lights)} lights, the limit is {s.max_lights}",
                422,
                f"{prefix}.lights",
            )
        if out.samples > s.max_samples:
            raise FacetError(
                f"{prefix}.output.samples: {out.samples}, the limit is {s.max_samples}",
                422,
                f"{prefix}.output.samples",
            )

    def resolve(self, name: str, where: str = "mesh") -> ResolvedMesh:
        """A built-in name or the hash of an uploaded mesh; nothing else (no paths, no URLs)."""
        if name in self.builtins:
            digest, item = self.builtins[name]
            if item["triangles"] > self.settings.max_triangles:
                raise FacetError(f"{name} has {item['triangles']} triangles, over the limit of "
                    f"{self.settings.max_triangles}", 413, where)
            return ResolvedMesh(MeshRef(digest, "builtin", name))
        upload = self.uploads.get(name) if HASH_RE.fullmatch(name) else None
        if upload is None and self.store is not None and HASH_RE.fullmatch(name):
            return ResolvedMesh(MeshRef(name, "upload", "mesh"), in_store=True)  # read in ``run``
        if upload is None:
            raise self.unknown(name, where)
        return ResolvedMesh(
            MeshRef(name, "upload", upload.name, upload.file_type), upload.data, siblings=upload.siblings
        )

    async def upload(
        self, part: Any, file_type: str | None, siblings: dict[str, bytes] | None = None
    ) -> ResolvedMesh:
        """A mesh file part (and the extra file parts it names: an OBJ's MTL, a glTF's buffers),
        hashed together; nothing is ever opened by name."""
        if not isinstance(part, UploadFile):
            raise FacetError("mesh: expected a file part", 422, "mesh")
        data = await part.read()
        if not data:
            raise FacetError("mesh: the file is empty", 422, "mesh")
        filename = (part.filename or "mesh").replace("\\", "/").rsplit("/", 1)[-1]
        stem, dot, ext = filename.rpartition(".")
        kind = (file_type or (ext if dot else "")).strip().lower().lstrip(".") or None
        if kind is not None and kind not in FORMATS:
            raise FacetError(
                f"mesh: unsupported format '{kind[:20]}'; supported: {', '.join(FORMATS)}", 415, "mesh"
            )
        digest = await asyncio.to_thread(content_digest, data, siblings)
        name = upload_name(stem if dot else filename)
        known = self.uploads.get(digest)
        if known is not None:
            ref = MeshRef(digest, "upload", known.name, known.file_type)
            return ResolvedMesh(ref, known.data, siblings=known.siblings)
        return ResolvedMesh(MeshRef(digest, "upload", name, kind), data, fresh_upload=True, siblings=siblings)

    def unknown(self, name: str, where: str = "mesh") -> FacetError:
        return FacetError(f"unknown mesh {json.dumps(name[:64])}: not a built-in "
                          f"({', '.join(self.builtins)}) nor the hash of an uploaded mesh", 404, where)

    async def from_store(self, digest: str) -> ResolvedMesh:
        """The upload of ``digest`` read from the mesh store and verified (its bytes must hash to
        its name): 404 if the store has none; 500 if the object there is corrupt (the store's
        fault, not the request's: it is not used nor cached, and uploading the mesh again
        replaces it); 503 if the store cannot be reached."""
        assert self.store is not None
        try:
            stored = await asyncio.to_thread(self.store.get, digest)
        except CorruptStoreObject as exc:
            raise FacetError(f"mesh: the mesh store's object for {digest} is corrupt ({exc}); it is not "
                             "used: upload the mesh again to replace it", 500, "mesh") from None
        except (OSError, StorageError) as exc:
            raise FacetError(f"mesh: the mesh store cannot be read ({type(exc).__name__}: "
                             f"{str(exc)[:200]})", 503, "mesh") from None
        if stored is None:
            raise self.unknown(digest)
        ref = MeshRef(digest, "upload", upload_name(stored.name), stored.file_type)
        return ResolvedMesh(ref, stored.data, True, stored.siblings or None, from_store=True)

    async def keep(self, mesh: ResolvedMesh, info: MeshInfo) -> None:
        """A parsed upload into the store (unless it came from there: before the request is
        answered, so any replica can render its hash at once; 503 if it cannot be), then into
        the cache (only once stored, so a failed write is tried again by the next upload)."""
        assert mesh.data is not None
        if self.store is not None and not mesh.from_store:
            siblings = dict(mesh.siblings or {})
            stored = StoredMesh(mesh.ref.hash, mesh.ref.name, mesh.ref.file_type, mesh.data, siblings)
            try:
                await asyncio.to_thread(self.store.put, stored)
            except (OSError, StorageError) as exc:
                raise FacetError(f"mesh: the mesh store cannot be written ({type(exc).__name__}: "
                                 f"{str(exc)[:200]})", 503, "mesh") from None
        upload = Upload(mesh.data, mesh.ref.name, mesh.ref.file_type, info, mesh.siblings)
        self.uploads.put(mesh.ref.hash, upload, upload.nbytes)

    async def run(self, request: Request, work: Work, mesh: ResolvedMesh) -> Reply:
        request_id = getattr(request.state, "request_id", None)
        if mesh.in_store:
            mesh = await self.from_store(mesh.ref.hash)
        reply = await self.pool.submit(work, mesh.ref, mesh.data, request_id, mesh.siblings)
        if mesh.fresh_upload and mesh.data is not None and reply.mesh is not None:
            await self.keep(mesh, reply.mesh)
        if isinstance(reply.outcome, Image):
            request.state.render_s = reply.outcome.timings.get("total")
        return reply

    def not_modified(self, etag: str) -> Response:
        self.pool.metrics.cache_hits.labels("etag").inc()
        return Response(status_code=304, headers={"ETag": etag, "Cache-Control": self.cache_control()})

    def cache_control(self) -> str:
        return f"public, max-age={self.settings.cache_max_age_s}"

    def png(self, reply: Reply, etag: str) -> Response:
        image = reply.outcome
        assert isinstance(image, Image) and reply.mesh is not None
        headers = {
            "ETag": etag,
            "Cache-Control": self.cache_control(),
            "X-Render-Time": f"{float(image.timings.get('total', 0.0)):.4f}",
            "X-Shading": image.shading,
            "X-Variant": image.variant,
            "X-Precision": image.precision,
            "X-Samples": str(image.samples),
            "X-Mesh-Hash": reply.mesh.hash,
            "X-Retried": "1" if reply.retried else "0",
        }
        if reply.mesh.notes:  # what the file has that Facet does not draw (e.g. textures)
            headers["X-Mesh-Notes"] = header_text("; ".join(reply.mesh.notes), MAX_NOTES_HEADER)
        return Response(image.png, media_type=MEDIA_TYPES[image.format], headers=headers)
