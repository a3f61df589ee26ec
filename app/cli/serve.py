"""``facet serve``: the HTTP API under uvicorn. Binds 127.0.0.1 by default and refuses a
non-loopback address without ``FACET_API_TOKEN`` unless ``--insecure`` is given."""

from __future__ import annotations

import argparse
import ipaddress
import sys

import uvicorn
from pydantic import ValidationError

from app.service import create_app
from app.service.http_guard import http_protocol
from app.settings.service import Settings


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False  # a host name: it may resolve anywhere


def bind_refusal(host: str, token: str | None, insecure: bool) -> str | None:
    """Why binding ``host`` is refused, or None."""
    if is_loopback(host) or token or insecure:
        return None
    return (
        f"refusing to serve on {host} without a token: set FACET_API_TOKEN, "
        "or pass --insecure to serve without authentication"
    )


def cmd_serve(args: argparse.Namespace) -> int:
    try:
        overrides = {"workers": args.workers} if args.workers is not None else {}
        settings = Settings(**overrides)
    except ValidationError as exc:
        errors = "; ".join(f"FACET_{'_'.join(map(str, e['loc'])).upper()}: {e['msg']}" for e in exc.errors())
        print(f"facet: error: {errors}", file=sys.stderr)
        return 2
    refusal = bind_refusal(args.host, settings.token(), args.insecure)
    if refusal:
        print(f"facet: error: {refusal}", file=sys.stderr)
        return 2
    app = create_app(settings)
    http = http_protocol(app.state.service)  # h11 with the guards of http_guard (plain h11 if it cannot be)
    uvicorn.run(
        app,
        host=args.host,
        port=args.port,
        http=http,
        # the guarded protocol caps connections at accept; plain h11 gets uvicorn's own cap (503)
        limit_concurrency=settings.max_connections if isinstance(http, str) else None,
        access_log=False,  # the app writes one JSON line per request
        log_level=args.log_level,
        timeout_graceful_shutdown=int(settings.shutdown_timeout_s) or None,
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="serve the HTTP API (uvicorn)")
    p.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--workers", type=int, help="render worker processes (default: $FACET_WORKERS)")
    p.add_argument("--insecure", action="store_true", help="allow a public bind without a token")
    p.add_argument("--log-level", default="info", choices=["critical", "error", "warning", "info", "debug"])
    p.set_defaults(func=cmd_serve)
