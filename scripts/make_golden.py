#!/usr/bin/env python3
"""Regenerate tests/golden/*.png (and *.json, the scene of each) from tests/golden_cases.py."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.common.files import write_atomic  # noqa: E402
from app.gpu import GLRenderer  # noqa: E402
from app.mesh import load_builtin  # noqa: E402
from app.pipeline import render_png  # noqa: E402
from tests.golden_cases import CASES  # noqa: E402

GOLDEN = ROOT / "tests" / "golden"


def main() -> int:
    renderer = GLRenderer()
    print(f"renderer: {renderer.info()['renderer']}")
    for name, (mesh_name, scene) in CASES.items():
        result = render_png(renderer, scene, load_builtin(mesh_name), compress_level=9)
        write_atomic(GOLDEN / f"{name}.png", result.png)
        write_atomic(
            GOLDEN / f"{name}.json",
            (f'{{"mesh": "{mesh_name}", "scene": {scene.canonical_json()}}}\n').encode(),
        )
        print(f"{name}: {mesh_name} {result.variant}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
