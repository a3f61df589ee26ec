"""The one error type of Facet: a user-facing failure with an HTTP status and the field at fault.

Every layer raises it (or a subclass that only names where it comes from); the HTTP service answers
it as JSON ``{"status", "message", "field", "request_id"}``, the CLI prints its message and exits
with status 2 (4xx) or 1 (5xx), the batch records it as a file's failure reason. Nothing converts
one error type into another.
"""

from __future__ import annotations


class FacetError(Exception):
    """One clear line for users (``message``), an HTTP ``status``, the request ``field`` at fault
    (dotted path, or None) and extra response ``headers`` (e.g. Retry-After)."""

    default_status = 422
    default_field: str | None = None

    def __init__(
        self,
        message: str,
        status: int | None = None,
        field: str | None = None,
        headers: dict[str, str] | None = None,
    ):
        message = " ".join(str(message).split())
        super().__init__(message)
        self.message = message
        self.status = self.default_status if status is None else int(status)
        self.field = self.default_field if field is None else field
        self.headers = dict(headers or {})

    def with_field(self, field: str | None) -> FacetError:
        """The same error naming another field (e.g. a query parameter instead of a scene path)."""
        return type(self)(self.message, self.status, field, self.headers)


class MeshError(FacetError, ValueError):
    """Bad mesh input (422 invalid content, 415 unsupported format, 413 over a limit, 404 unknown
    built-in)."""

    default_field = "mesh"


class UsageError(FacetError, ValueError):
    """Bad arguments or scene data given to a front door (a flag, a batch option, a view name)."""
