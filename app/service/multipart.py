"""Multipart bodies parsed into memory, never onto disk.

Starlette's ``Request.form()`` keeps each file part in a ``SpooledTemporaryFile`` that rolls over
to a file in the temporary directory past 1 MiB (``MultiPartParser.spool_max_size``). Here every
part's spool is larger than the whole body may be (``FACET_MAX_BODY_BYTES``, enforced on the
stream by the edge), so it never rolls over: an upload is bytes in memory only, and the memory it
takes is what the edge's budget of body bytes in flight (app/service/admission.py) admitted."""

from __future__ import annotations

from starlette.datastructures import FormData, UploadFile
from starlette.formparsers import MultiPartParser
from starlette.requests import Request


async def read_form(request: Request, max_files: int, max_fields: int, max_body_bytes: int) -> FormData:
    """The request's multipart form, every part in memory (at most ``max_body_bytes`` each)."""
    parser = MultiPartParser(
        request.headers,
        request.stream(),
        max_files=max_files,
        max_fields=max_fields,
        max_part_size=max_body_bytes,
    )
    parser.spool_max_size = max_body_bytes + 1  # the body never passes it: no rollover to disk
    form = await parser.parse()
    if any(on_disk(value) for _, value in form.multi_items()):  # cannot happen: said loudly if it did
        raise RuntimeError("a multipart part rolled over to a temporary file")
    return form


def on_disk(value: object) -> bool:
    """Whether a form value is a file part spooled to a temporary file."""
    return isinstance(value, UploadFile) and bool(getattr(value.file, "_rolled", False))
