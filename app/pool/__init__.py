"""Supervised render processes, one GL context each, fed by slot threads; typed job and reply
messages. The HTTP service renders only through this package (never app.gpu directly)."""

from app.pool.messages import (
    Image,
    MeshInfo,
    MeshRef,
    Parsed,
    ParseWork,
    ProbeWork,
    RenderWork,
    Reply,
    SheetWork,
    Work,
)
from app.pool.pool import RenderPool

__all__ = [
    "Image", "MeshInfo", "MeshRef", "ParseWork", "Parsed", "ProbeWork", "RenderPool", "RenderWork", "Reply",
    "SheetWork", "Work",
]
