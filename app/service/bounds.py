"""Bounds on request bodies by what they carry, checked before anything is parsed (issue 19).

A JSON body (``Content-Type: application/json``: a render or a sheet request) needs kilobytes, so
it is held to ``FACET_MAX_JSON_BYTES`` (default 512 KiB), not to the mesh upload's
``FACET_MAX_BODY_BYTES``: the edge middleware (app/service/middleware.py) takes ``body_limit`` as
the request's body limit, so it is enforced as that is: on a declared Content-Length before a byte
is read, and on the stream (a chunked body is cut off past it, 413 with ``Connection: close``).
A multipart body keeps the upload limit, and its JSON part (``scene``, ``sheet``) is held to the
JSON bound before pydantic sees it (``json_part``). Why the bound matters: pydantic parses a
whole JSON document into values before a ``max_length`` is checked, about 25-35 bytes of memory
per byte of a list of numbers or empty objects (measured: 512 KiB of ``variations: [{}, ...]``
peaks at +18 MiB).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from starlette.datastructures import UploadFile

from app.common.errors import FacetError
from app.settings.service import Settings

JSON_TYPE = "application/json"


def is_json(headers: Mapping[str, str]) -> bool:
    """Whether the request declares a JSON body (media type, parameters ignored)."""
    return headers.get("content-type", "").split(";")[0].strip().lower() == JSON_TYPE


def body_limit(settings: Settings, headers: Mapping[str, str]) -> int:
    """The most bytes this request's body may have: the JSON bound for a JSON body (never more
    than the body limit), the body limit otherwise. ``headers``: lower-case names."""
    if is_json(headers):
        return min(settings.max_json_bytes, settings.max_body_bytes)
    return settings.max_body_bytes


def json_part(value: Any, field: str, limit: int) -> str | bytes:
    """A multipart JSON part (a text field or a file part) as text, at most ``limit`` bytes (413
    naming ``field`` otherwise); an absent part is the empty object."""
    if value is None:
        return "{}"
    if isinstance(value, UploadFile):
        data: str | bytes = value.file.read(limit + 1)  # never more than one byte past the bound
        size = len(data)
    else:
        data = str(value)
        size = len(data.encode("utf-8", "surrogatepass"))
    if size > limit:
        raise FacetError(
            f"{field}: the JSON part is over the limit of {limit} bytes (FACET_MAX_JSON_BYTES)", 413, field
        )
    return data or "{}"
