"""The edge of the HTTP service, as pure ASGI middleware: the request id, bearer-token auth
(constant-time; with a token set, only the allow-list ``PUBLIC_PATHS``/``PUBLIC_PREFIXES`` answers
without it), the body-size limit enforced on the byte stream (a chunked upload without
Content-Length is cut off too), the body deadline (a client trickling its body is cut off), the JSON
access-log line and the request metrics (labels from closed sets: app/service/edge_policy.py), and
the budget of body bytes in flight (app/service/admission.py). A refusal (401, 413, 415, 429, 503)
and a body refused mid-stream are answered with ``Connection: close``, so the server stops reading
the rest; with a token set, cacheable answers are private to it."""

from __future__ import annotations

import asyncio
import hmac
import json
import logging
import re
import sys
import time
import uuid
from collections.abc import MutableMapping
from typing import TYPE_CHECKING, Any

from app.common.errors import FacetError
from app.service.admission import BodyAccount, UploadBudget
from app.service.bounds import body_limit
from app.service.edge_policy import (
    answer_headers,
    duplicate_authorization,
    has_body,
    method_label,
    route_label,
)
from app.service.errors import error_response

if TYPE_CHECKING:
    from app.service.state import Service

access_log = logging.getLogger("facet.access")
REQUEST_ID_RE = re.compile(r"[A-Za-z0-9._-]{1,64}")

# With a token set, these answer without it (an allow-list: every other path needs the token). They
# hold no data: the playground page and its assets, the API docs (Swagger UI, ReDoc, their assets
# from fastapi-offline) and the OpenAPI document, /healthz, and /readyz (the status only: its worker
# details need the token, see ``authorized``). Whatever is mounted under a prefix is public too.
PUBLIC_PATHS = frozenset(
    {"/", "/healthz", "/readyz", "/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc"}
)
PUBLIC_PREFIXES = ("/playground/", "/static-offline-docs/")


def is_public(path: str) -> bool:
    return path in PUBLIC_PATHS or path.startswith(PUBLIC_PREFIXES)


def authorized(scope: MutableMapping[str, Any]) -> bool:
    """Whether the request carried the valid token (True when no token is configured)."""
    return bool(scope.get("state", {}).get("authorized", False))


def client_request_id(headers: dict[str, str]) -> str:
    """The client's ``X-Request-Id`` if it is a short token, else a new one."""
    given = headers.get("x-request-id", "")
    return given if REQUEST_ID_RE.fullmatch(given) else uuid.uuid4().hex[:16]


def configure_access_log() -> None:
    """One JSON line per request on stderr (once per process)."""
    if access_log.handlers:
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    access_log.addHandler(handler)
    access_log.setLevel(logging.INFO)
    access_log.propagate = False


class BodyAborted(Exception):
    """Raised from ``receive`` when the body is refused mid-stream; answered here."""


class BodyTooLarge(BodyAborted):
    """The body passed the size limit (413)."""


class BodyTimeout(BodyAborted):
    """The body did not arrive in time (408)."""


class BodySpent(BodyAborted):
    """The body's bytes passed the budget of body bytes in flight (503)."""


class Edge:
    """Pure ASGI middleware: request id, bearer auth, the body limit on the stream, the body-bytes
    budget, the JSON access log line and the request metrics."""

    def __init__(self, app: Any, service: Service, budget: UploadBudget):
        self.app, self.service, self.budget = app, service, budget
        self.token = service.settings.token()

    def _token_valid(self, headers: dict[str, str]) -> bool:
        if self.token is None:
            return True
        scheme, _, credential = headers.get("authorization", "").partition(" ")
        # compare_digest always: the time taken says nothing of the token, whatever the scheme
        matches = hmac.compare_digest(credential.strip().encode(), self.token.encode())
        return scheme.lower() == "bearer" and matches

    def _gate(
        self, scope: dict[str, Any], headers: dict[str, str], account: BodyAccount
    ) -> FacetError | None:
        path = scope.get("path", "")
        twice = duplicate_authorization(scope.get("headers", []))
        if twice is not None:
            return twice
        scope.setdefault("state", {})["authorized"] = valid = self._token_valid(headers)
        if not valid and not is_public(path):
            return FacetError(
                "a valid bearer token is required (Authorization: Bearer ...)",
                401,
                "authorization",
                {"WWW-Authenticate": "Bearer"},
            )
        declared = headers.get("content-length", "")
        limit = body_limit(self.service.settings, headers)  # a JSON body: FACET_MAX_JSON_BYTES
        if declared.isdigit() and int(declared) > limit:
            return FacetError(
                f"the request body ({declared} bytes) is over the limit of {limit} bytes", 413, "body"
            )
        if path.startswith("/v1/render") and self.service.pool.full():
            # shed load before any parsing: an overloaded server spends next to nothing on refusals
            error = self.service.pool.queue_full()
            close = {"Connection": "close"} if has_body(headers) else {}  # its body is not read
            return FacetError(error.message, error.status, None, {**error.headers, **close})
        if declared.isdigit() and not account.reserve_declared(int(declared)):
            return self.budget.spent()  # nothing of the body is read
        return None

    def _aborted(self, aborted: BodyAborted, limit: int) -> FacetError:
        close = {"Connection": "close"}  # the rest of the body is not read
        if isinstance(aborted, BodySpent):
            return self.budget.spent()
        if isinstance(aborted, BodyTooLarge):
            return FacetError(f"the request body is over the limit of {limit} bytes", 413, "body", close)
        seconds = self.service.settings.body_timeout_s
        return FacetError(f"the request body did not arrive within {seconds:g} s", 408, "body", close)

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
        state = scope.setdefault("state", {})
        state["request_id"] = request_id = client_request_id(headers)
        sent = {"status": 500, "bytes": 0, "started": False}
        limit, received, body_done = body_limit(self.service.settings, headers), 0, False
        account, private, announced = BodyAccount(self.budget), self.token is not None, has_body(headers)
        body_deadline = time.monotonic() + self.service.settings.body_timeout_s

        async def send_logged(message: MutableMapping[str, Any]) -> None:
            if message["type"] == "http.response.start":
                sent["status"], sent["started"] = message["status"], True
                unread = announced and not body_done
                out = answer_headers(message["status"], list(message.get("headers", [])), private, unread)
                message = {**message, "headers": [*out, (b"x-request-id", request_id.encode())]}
            elif message["type"] == "http.response.body":
                sent["bytes"] = int(sent["bytes"]) + len(message.get("body", b""))
            await send(message)

        async def receive_limited() -> dict[str, Any]:
            nonlocal received, body_done
            if body_done:  # later calls wait for a disconnect: no deadline
                return dict(await receive())
            try:
                message = await asyncio.wait_for(receive(), max(0.0, body_deadline - time.monotonic()))
            except asyncio.TimeoutError:
                raise BodyTimeout from None
            if message["type"] == "http.request":
                chunk = len(message.get("body", b""))
                received += chunk
                self.service.body_bytes.inc(chunk)
                body_done = not message.get("more_body", False)
                if received > limit:
                    raise BodyTooLarge
                if not account.arrived(received):
                    raise BodySpent
            return dict(message)

        async def answer(error: FacetError) -> None:
            response = error_response(error, request_id)
            await response(scope, receive, send_logged)

        try:
            error = self._gate(scope, headers, account)
            if error is not None:
                await answer(error)
            else:
                await self.app(scope, receive_limited, send_logged)
        except BodyAborted as aborted:
            if not sent["started"]:
                await answer(self._aborted(aborted, limit))
        finally:
            account.release()
            self._record(scope, state, sent, request_id, time.perf_counter() - start)

    def _record(
        self, scope: dict[str, Any], state: dict[str, Any], sent: dict[str, Any], rid: str, elapsed: float
    ):
        label = route_label(scope)
        self.service.requests.labels(method_label(scope.get("method", "")), label, str(sent["status"])).inc()
        self.service.latency.labels(label).observe(elapsed)
        if not self.service.settings.access_log:
            return
        render = state.get("render_s")
        line = {
            "ts": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime())
            + f".{int(time.time() * 1000) % 1000:03d}Z",
            "id": rid,
            "method": scope.get("method"),
            "path": scope.get("path"),
            "query": scope.get("query_string", b"").decode("latin-1")[:200] or None,
            "status": sent["status"],
            "bytes": sent["bytes"],
            "ms": round(elapsed * 1000, 2),
            "render_ms": None if render is None else round(float(render) * 1000, 2),
            "client": (scope.get("client") or ("", 0))[0],
        }
        access_log.info(json.dumps(line, separators=(",", ":")))
