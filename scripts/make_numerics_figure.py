#!/usr/bin/env python3
"""docs/img/highlight-naive-vs-stable.png: a highlight at m = 1e6, zoomed onto its peak, rendered
with the naive pow(R.V, m) (left), Facet's stable form (middle) and the float64 reference (right).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.common.files import write_atomic  # noqa: E402
from app.gpu import GLRenderer  # noqa: E402
from app.image.png import encode_png  # noqa: E402
from app.image.tone import quantize  # noqa: E402
from app.mesh import load_builtin  # noqa: E402
from app.oracle import render_reference  # noqa: E402
from tests.gpu.test_extremes import zoomed_on_highlight  # noqa: E402

M, HALF_WIDTH, SCALE = 1e6, 3e-3, 4


def main() -> int:
    scene = zoomed_on_highlight(M, HALF_WIDTH)
    mesh = load_builtin("icosphere5")
    renderer = GLRenderer()
    naive = renderer.render(scene, mesh, shading="phong", naive_specular=True).rgb
    stable = renderer.render(scene, mesh, shading="phong").rgb
    reference = render_reference(scene, mesh, "phong").rgb
    gap = np.ones((naive.shape[0], 2, 3))
    strip = np.concatenate([naive, gap, stable, gap, reference], axis=1)
    pixels = quantize(np.clip(strip, 0, 1), 8)
    big = np.asarray(
        Image.fromarray(pixels).resize((pixels.shape[1] * SCALE, pixels.shape[0] * SCALE), Image.NEAREST)
    )
    out = ROOT / "docs" / "img" / "highlight-naive-vs-stable.png"
    write_atomic(out, encode_png(big, 9))
    print(
        f"{out}: max |naive - reference| = {np.abs(naive - reference).max():.3f}, "
        f"max |stable - reference| = {np.abs(stable - reference).max():.4f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
