"""Compiled programs, one per variant key and GL context (the key's GLSL comes from
app/plan/variants.py): llvmpipe JITs every program, so each is compiled once and kept."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from app.plan.variants import VariantKey, assemble, assemble_clamp8, assemble_compute, assemble_resolve


@dataclass
class ProgramCache:
    """Compiles each variant once per GL context. ``ctx`` is a moderngl.Context."""

    ctx: Any
    activate: Callable[[], None] = lambda: None  # makes the owning context current
    programs: dict[Any, Any] = field(default_factory=dict)  # VariantKey or ("compute", key)
    hits: int = 0
    misses: int = 0
    compile_seconds: float = 0.0

    def get(self, key: VariantKey) -> Any:
        program = self.programs.get(key)
        if program is not None:
            self.hits += 1
            return program
        self.misses += 1
        self.activate()
        start = time.perf_counter()
        vertex, fragment = assemble(key)
        program = self.ctx.program(vertex_shader=vertex, fragment_shader=fragment)
        self.compile_seconds += time.perf_counter() - start
        self.programs[key] = program
        return program

    def compute(self, key: VariantKey) -> Any:
        """The compute program for ``key`` (cached like the draw programs)."""
        return self._compute(("compute", key), lambda: assemble_compute(key))

    def clamp8(self, multisample: bool) -> Any:
        """The compute program of the GPU 8-bit read back."""
        return self._compute(("compute", "clamp8", multisample), lambda: assemble_clamp8(multisample))

    def resolve(self) -> Any:
        """The compute program of the MSAA resolve of the float image."""
        return self._compute(("compute", "resolve"), assemble_resolve)

    def _compute(self, cache_key: tuple[Any, ...], source: Callable[[], str]) -> Any:
        program = self.programs.get(cache_key)
        if program is None:
            self.activate()
            program = self.ctx.compute_shader(source())
            self.programs[cache_key] = program
        return program

    def stats(self) -> dict[str, float]:
        total = self.hits + self.misses
        return {
            "programs": len(self.programs),
            "hits": self.hits,
            "misses": self.misses,
            "hit_rate": self.hits / total if total else 0.0,
            "compile_seconds": self.compile_seconds,
        }
