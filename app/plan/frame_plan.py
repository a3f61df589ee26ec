"""The ``FramePlan``: everything one render decides, resolved once from (Scene, Mesh) before any
GL call, and used alike by the GPU renderer (app/gpu) and the float64 oracle (app/oracle):

- the shading mode (``auto`` chooses here, with its reason; nothing downstream looks at
  ``scene.shading`` again),
- the view (camera matrices) and the lighting resolved to numbers in normalised space,
- the materials per part where the mesh has its own (app/plan/surfaces.py),
- the vertex data the mode needs (and the normal options it is computed with),
- the shader variant key: only the terms the scene uses,
- the framebuffer: its precision and how it is read back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from app.image.tone import plain_8bit
from app.mesh import Mesh
from app.plan.auto import choose_shading
from app.plan.lighting import Lighting, fit_to_one, resolve_lighting
from app.plan.surfaces import resolve_surfaces
from app.plan.variants import Shading, VariantKey, variant_for
from app.plan.vertex_data import VertexData
from app.plan.view import View, make_view
from app.scene import Output, Scene

Readback = Literal["bytes", "clamp8", "float"]
Precision = Literal["unorm8", "srgb8", "float16", "float32"]


def choose_target(out: Output, readback: Readback | None = None) -> tuple[Precision, Readback]:
    """The framebuffer an output needs (``output.precision: auto``), and how it is read back.

    - tone clamp or fit, 8 bits, no alpha channel: an 8-bit target (SRGB8_ALPHA8 for sRGB output:
      the driver decodes, resolves and blends in linear light, as the host composites), resolved by
      the driver, its RGB bytes read back;
    - normalize or log with 8 bits: float16 (its 11-bit mantissa is 0.12 levels at the top of
      an 8-bit image: measured in docs/speed-accuracy.md);
    - 16 bits: float32.
    An explicit ``output.precision`` is honoured (float32 with the plain 8-bit output is the GPU
    tone clamp of app/gpu/readback8.py, bit for bit the host's). A forced ``readback`` ("float",
    "clamp8": tests, benchmarks) draws into the float target."""
    if readback is not None:  # a float read back, forced: the float target of the output
        return ("float16" if out.precision == "float16" else "float32"), readback
    precision: Precision
    if out.precision == "auto":
        if out.tone in ("clamp", "fit") and out.bits == 8 and not out.transparent:
            precision = "srgb8" if out.srgb else "unorm8"
        else:
            precision = "float32" if out.bits == 16 else "float16"
    elif out.precision == "unorm8":
        precision = "srgb8" if out.srgb else "unorm8"
    else:
        precision = out.precision
    if precision in ("unorm8", "srgb8"):
        return precision, "bytes"
    return precision, "clamp8" if precision == "float32" and plain_8bit(out) else "float"


@dataclass(frozen=True)
class FramePlan:
    scene: Scene
    shading: Shading
    reason: str  # why this mode ("requested", or auto's explanation)
    view: View
    lighting: Lighting
    vertex_data: VertexData
    variant: VariantKey
    precision: Precision  # of the colour target the frame is drawn into
    readback: Readback  # bytes: an 8-bit target's RGB; clamp8: GPU tone clamp + quantisation; float

    @property
    def output(self) -> Output:
        return self.scene.output

    @property
    def label(self) -> str:
        """The variant label reported with an image (X-Variant, manifest, ``facet render -v``):
        the shader variant and the framebuffer's precision."""
        return f"{self.variant.label()}+{self.precision}"


def build_plan(
    scene: Scene,
    mesh: Mesh,
    *,
    shading: Shading | None = None,
    naive_specular: bool = False,
    uber: bool = False,
    readback: Readback | None = None,
) -> FramePlan:
    """Resolve ``scene`` for ``mesh``. ``shading`` forces a mode (benchmarks, tests; default: the
    scene's, ``auto`` chosen here); ``naive_specular`` and ``uber`` pick the benchmark's reference
    variants; ``readback`` forces a float read back (default: what ``choose_target`` picks)."""
    out = scene.output
    view = make_view(scene.camera, out.width, out.height, mesh.to_normalized)
    lighting = resolve_lighting(scene, view, mesh.center, mesh.radius, resolve_surfaces(scene, mesh))
    if out.tone == "fit":
        lighting = fit_to_one(lighting)
    if shading is not None or scene.shading != "auto":
        mode: Shading = shading or scene.shading  # type: ignore[assignment]
        reason = "requested"
    else:
        mode, reason = choose_shading(scene, mesh, view, lighting)
    if uber:
        surfaces = lighting.surfaces
        variant = VariantKey(shading=mode, uber=True, materials=surfaces is not None,
                             textured=surfaces is not None and surfaces.textured,
                             alpha_mask=surfaces is not None and surfaces.alpha_mask)
    else:
        variant = variant_for(lighting, mode, mesh.closed, naive_specular)
    precision, target_readback = choose_target(out, readback)
    return FramePlan(
        scene=scene,
        shading=mode,
        reason=reason,
        view=view,
        lighting=lighting,
        vertex_data=VertexData.for_shading(mode, scene.normals, lighting.surfaces),
        variant=variant,
        precision=precision,
        readback=target_readback,
    )
