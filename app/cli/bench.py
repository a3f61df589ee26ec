"""``facet bench KIND``: the benchmarks of app/bench/ (they measure; tests never assert on time)."""

from __future__ import annotations

import argparse

from app.bench import registrations
from app.cli import bench_engines


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser("bench", help="benchmarks (medians, machine stated)")
    kinds = parser.add_subparsers(dest="bench_kind", required=True)
    for register_kind in registrations():
        register_kind(kinds)
    bench_engines.register(kinds)  # here, not in app/bench: it runs app.batch, a sibling layer of app.bench
