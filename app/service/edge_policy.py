"""What the edge middleware decides from a request's head and adds to every answer, as pure
functions: the closed label sets of the request metrics (nothing a client invents becomes a label),
the refusals that close their connection, and private caching when a token is set."""

from __future__ import annotations

from typing import Any

from app.common.errors import FacetError

# the methods of RFC 9110 (and PATCH); any other is counted as OTHER
METHOD_LABELS = frozenset({"GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS", "TRACE", "CONNECT"})
OTHER_METHOD = "OTHER"
OTHER_ROUTE = "other"  # a path no route matched: its text is the client's, never a label

# refusals whose connection is closed after the answer: the rest of the request (its body, a
# pipelined next request) is not read
CLOSING_STATUSES = frozenset({401, 413, 415, 429, 503})
CLOSE = (b"connection", b"close")


def method_label(method: str) -> str:
    return method if method in METHOD_LABELS else OTHER_METHOD


def route_label(scope: dict[str, Any]) -> str:
    """The matched route's template (``/v1/render/{mesh}``) or mount path, else ``other``."""
    path = getattr(scope.get("route"), "path", None)
    return path if isinstance(path, str) and path else OTHER_ROUTE


def duplicate_authorization(raw_headers: list[tuple[bytes, bytes]]) -> FacetError | None:
    """Two ``Authorization`` headers are ambiguous (which one is the credential?): a 400."""
    if sum(1 for name, _ in raw_headers if name.lower() == b"authorization") > 1:
        return FacetError("the Authorization header is given more than once", 400, "authorization")
    return None


def has_body(headers: dict[str, str]) -> bool:
    """Whether a request head announces a body (a length other than 0, or chunked)."""
    return headers.get("content-length", "") not in ("", "0") or "transfer-encoding" in headers


def answer_headers(
    status: int, headers: list[tuple[bytes, bytes]], private: bool, body_unread: bool
) -> list[tuple[bytes, bytes]]:
    """An answer's headers as they go out: ``Connection: close`` on a refusal and on any answer
    given before the request's body was all read (``body_unread``: the rest is never read); with a
    token set (``private``), a cacheable answer is ``Cache-Control: private`` and varies by
    ``Authorization`` (a shared cache must not hand one client's image to another)."""
    out = list(headers)
    names = {name.lower() for name, _ in out}
    if (status in CLOSING_STATUSES or body_unread) and b"connection" not in names:
        out.append(CLOSE)
    if private and b"cache-control" in names:
        out = [
            (name, b"private" + value[len(b"public"):] if name.lower() == b"cache-control"
             and value.lower().startswith(b"public") else value)
            for name, value in out
        ]
        out.append((b"vary", b"Authorization"))
    return out
