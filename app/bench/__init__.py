"""Benchmarks behind ``facet bench KIND``. Each module here with a ``register(subparsers)``
function adds one KIND (accuracy, variants, scaling, http, soak, peers, ...)."""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable


def registrations() -> list[Callable]:
    found = []
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        register = getattr(module, "register", None)
        if register is not None:
            found.append(register)
    return found
