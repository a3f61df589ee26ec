"""What to draw, decided once per render and free of GL: the ``FramePlan`` (shading choice, view,
lighting resolved to numbers, vertex data, shader variant and GLSL assembly, framebuffer)."""

from app.plan.frame_plan import FramePlan, build_plan
from app.plan.lighting import Lighting, resolve_lighting, uses_specular
from app.plan.variants import Shading, VariantKey
from app.plan.vertex_data import Geometry, VertexData
from app.plan.view import View, make_view

__all__ = [
    "FramePlan", "Geometry", "Lighting", "Shading", "VariantKey", "VertexData", "View", "build_plan",
    "make_view", "resolve_lighting", "uses_specular",
]
