"""What a render returns: the float image before tone mapping (``Frame``) or, for the default
output, the 8-bit image tone mapped on the GPU (``Frame8``). Arrays are top row first."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from app.plan.variants import Shading, VariantKey


@dataclass
class Frame:
    """A rendered float image before tone mapping. Arrays are top row first."""

    rgb: np.ndarray  # (H, W, 3) float32 straight linear intensities (0 where uncovered)
    alpha: np.ndarray  # (H, W) float32 coverage
    shading: Shading
    variant: VariantKey
    samples: int  # MSAA samples actually used
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])


@dataclass
class Frame8:
    """A rendered image tone mapped (clamp) and quantised to 8 bits on the GPU, top row first."""

    rgb8: np.ndarray  # (H, W, 3) uint8
    shading: Shading
    variant: VariantKey
    samples: int
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def width(self) -> int:
        return int(self.rgb8.shape[1])

    @property
    def height(self) -> int:
        return int(self.rgb8.shape[0])
