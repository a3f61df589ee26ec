"""The CPU truth: the model's equations in float64, the lecture's scanline rasteriser, and the
analytic sphere. It takes the same ``FramePlan`` as the GPU renderer."""

from app.oracle.illumination import depth_cue, illuminate
from app.oracle.reference import ReferenceImage, reference_image, render_reference
from app.oracle.sphere import analytic_sphere, intersect_sphere, pixel_rays

__all__ = [
    "ReferenceImage", "analytic_sphere", "depth_cue", "illuminate", "intersect_sphere", "pixel_rays",
    "reference_image", "render_reference",
]
