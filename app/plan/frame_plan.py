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
from app.plan.lighting import Lighting, resolve_lighting
from app.plan.surfaces import material_of, resolve_surfaces
from app.plan.variants import Shading, VariantKey, variant_for
from app.plan.vertex_data import VertexData
from app.plan.view import View, make_view
from app.scene import Output, Scene

Readback = Literal["clamp8", "float"]
Precision = Literal["float32"]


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
    readback: Readback  # clamp8: tone clamp + 8-bit quantisation on the GPU; float: the float image

    @property
    def output(self) -> Output:
        return self.scene.output

    @property
    def label(self) -> str:
        """The variant label reported with an image (X-Variant, manifest, ``facet render -v``)."""
        return self.variant.label()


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
    variants; ``readback`` forces the float image (default: the GPU 8-bit read back where the
    output is the plain 8-bit default)."""
    out = scene.output
    view = make_view(scene.camera, out.width, out.height, mesh.to_normalized)
    surfaces = resolve_surfaces(scene, mesh)
    material = material_of(scene, mesh) if surfaces is None else None
    lighting = resolve_lighting(scene, view, mesh.center, mesh.radius, material, surfaces)
    if shading is not None or scene.shading != "auto":
        mode: Shading = shading or scene.shading  # type: ignore[assignment]
        reason = "requested"
    else:
        mode, reason = choose_shading(scene, mesh, view, lighting)
    if uber:
        variant = VariantKey(shading=mode, uber=True, materials=surfaces is not None)
    else:
        variant = variant_for(lighting, mode, mesh.closed, naive_specular)
    return FramePlan(
        scene=scene,
        shading=mode,
        reason=reason,
        view=view,
        lighting=lighting,
        vertex_data=VertexData.for_shading(mode, scene.normals, surfaces),
        variant=variant,
        precision="float32",
        readback=readback or ("clamp8" if plain_8bit(out) else "float"),
    )
