"""Shader variants: a frozen key -> GLSL source, pure string work (app/gpu/programs.py compiles
and caches the programs).

One source per stage (``mesh.vert``, ``mesh.frag``) plus the shared ``lighting.glsl`` chunk;
variants differ only in their ``#define`` lines, and a variant contains only the terms a scene
needs (no specular code when Ks = 0, no attenuation without point lights, constant V for an
infinite viewer, no depth cue when it is off). Up to 8 lights of a kind their counts are constants
of the variant (data in a uniform block); above that one variant loops over a storage buffer.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Literal

from app.common import resources
from app.plan.lighting import Lighting

GLSL_VERSION = "#version 430 core"
MAX_COMPILED_LIGHTS = 8  # lights of a kind compiled in as constants; more: a storage buffer
RUNTIME = -1  # a light count read at run time (the storage-buffer variant)
Shading = Literal["flat", "gouraud", "phong"]


@dataclass(frozen=True)
class VariantKey:
    """Everything that changes the program text. Hashable; equal keys share one program."""

    shading: Shading
    specular: Literal["phong", "blinn"] | None = None
    directional: int = 0  # directional lights compiled in (1..MAX_COMPILED_LIGHTS), RUNTIME, or 0
    point: int = 0  # point lights, the same
    viewer_local: bool = False
    depth_cue: bool = False
    two_sided: bool = True
    naive_specular: bool = False
    uber: bool = False
    materials: bool = False  # per-part materials from a table, per vertex (MATERIALS)
    textured: bool = False  # Od times a texel per pixel (TEXTURED), with materials
    alpha_mask: bool = False  # texels below a part's alpha cutoff are not drawn (ALPHA_MASK)

    def _mesh_labels(self) -> list[str]:
        return ["parts"] * self.materials + ["tex"] * self.textured + ["mask"] * self.alpha_mask

    def _mesh_defines(self) -> list[str]:
        return [name for name, on in (("MATERIALS", self.materials), ("TEXTURED", self.textured),
                                      ("ALPHA_MASK", self.alpha_mask)) if on]

    def defines(self) -> list[str]:
        """The ``#define`` names of this variant, in a fixed order."""
        names = [f"SHADING_{self.shading.upper()}", *self._mesh_defines()]
        if self.uber:
            every = ["UBER", "HAS_DIRECTIONAL", "HAS_POINT", "LIGHTS_STORAGE", "VIEWER_LOCAL", "DEPTH_CUE"]
            return [*names, *every, "TWO_SIDED"]
        if self.specular:
            names.append(f"SPECULAR_{self.specular.upper()}")
            if self.naive_specular:
                names.append("NAIVE_SPECULAR")
        names += self._light_defines()
        if self.viewer_local and self.specular:
            names.append("VIEWER_LOCAL")
        if self.depth_cue:
            names.append("DEPTH_CUE")
        if self.two_sided:
            names.append("TWO_SIDED")
        return names

    def _light_defines(self) -> list[str]:
        """Up to MAX_COMPILED_LIGHTS of each kind the counts are constants (loops the compiler can
        unroll, data in a uniform block); with more of either kind, one storage-buffer variant."""
        names = [n for n, on in (("HAS_DIRECTIONAL", self.directional), ("HAS_POINT", self.point)) if on]
        if RUNTIME in (self.directional, self.point):
            return [*names, "LIGHTS_STORAGE"]
        if names:
            names.append("LIGHTS_UNIFORM")
        return names + [f"NUM_DIR_LIGHTS {self.directional}", f"NUM_POINT_LIGHTS {self.point}"] * bool(names)

    def label(self) -> str:
        """Short human-readable name, e.g. ``phong+blinn+dir1+local`` (``dir*``: counted at run time)."""
        if self.uber:
            return "+".join([f"{self.shading}+uber", *self._mesh_labels()])
        parts: list[str] = [self.shading]
        parts += [self.specular] if self.specular else ["nospec"]
        parts += [f"{kind}{'*' if count == RUNTIME else count}"
                  for kind, count in (("dir", self.directional), ("point", self.point)) if count]
        parts += ["local" if self.viewer_local else "infinite"] if self.specular else []
        parts += ["cue"] * self.depth_cue + ["2side"] * self.two_sided
        parts += ["naive"] * (self.naive_specular and bool(self.specular))
        parts += self._mesh_labels()
        return "+".join(parts)


def variant_for(
    lighting: Lighting, shading: Shading, mesh_closed: bool = False, naive_specular: bool = False
) -> VariantKey:
    """The smallest variant that renders ``lighting`` exactly."""
    specular = lighting.specular
    directional, point = len(lighting.directions), len(lighting.positions)
    if max(directional, point) > MAX_COMPILED_LIGHTS:  # one storage-buffer variant for any count
        directional, point = RUNTIME if directional else 0, RUNTIME if point else 0
    return VariantKey(
        shading=shading,
        specular=lighting.specular_model if specular else None,
        directional=directional,
        point=point,
        viewer_local=lighting.viewer_local and specular,
        depth_cue=lighting.cue_color is not None,
        two_sided=not mesh_closed and shading != "phong",  # Phong flips N per pixel anyway
        naive_specular=naive_specular and specular,
        materials=lighting.surfaces is not None,
        textured=lighting.surfaces is not None and lighting.surfaces.textured,
        alpha_mask=lighting.surfaces is not None and lighting.surfaces.alpha_mask,
    )


@cache
def _source(name: str) -> str:
    return resources.read_text("shaders", name)


def assemble(key: VariantKey) -> tuple[str, str]:
    """(vertex, fragment) GLSL for ``key``: version, defines, lighting chunk, stage source."""
    header = "\n".join([GLSL_VERSION, *(f"#define {d}" for d in key.defines()), ""])
    lighting = _source("lighting.glsl")
    return (
        header + lighting + "\n" + _source("mesh.vert"),
        header + lighting + "\n" + _source("mesh.frag"),
    )


def assemble_compute(key: VariantKey) -> str:
    """The compute program that evaluates ``illuminate`` at given points (``evaluate.comp``)."""
    header = "\n".join([GLSL_VERSION, *(f"#define {d}" for d in key.defines()), ""])
    return header + _source("lighting.glsl") + "\n" + _source("evaluate.comp")


def _resolve_header(multisample: bool) -> str:
    defines = ["#define MULTISAMPLE"] if multisample else []
    return "\n".join([GLSL_VERSION, *defines, _source("resolve.glsl")])


def assemble_clamp8(multisample: bool) -> str:
    """The compute program of the GPU 8-bit read back (``clamp8.comp``), resolving the MSAA
    samples itself when ``multisample``."""
    return _resolve_header(multisample) + "\n" + _source("clamp8.comp")


def assemble_resolve() -> str:
    """The compute program that resolves the MSAA samples of the float image (``resolve.comp``)."""
    return _resolve_header(True) + "\n" + _source("resolve.comp")
