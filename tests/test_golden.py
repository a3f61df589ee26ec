"""The lecture's figures against committed golden PNGs (tests/golden/, made by
scripts/make_golden.py). Tolerance: 2/255 per channel on 99.5 % of pixels; a failure writes
actual/expected/diff images to tests/_failures/."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app.image.png import decode_png
from app.mesh import load_builtin
from app.pipeline import render_png
from tests.golden_cases import CASES
from tests.imagecheck import compare_float

GOLDEN = Path(__file__).parent / "golden"


@pytest.mark.parametrize("name", sorted(CASES))
def test_golden(renderer, name: str) -> None:
    mesh_name, scene = CASES[name]
    expected = decode_png((GOLDEN / f"{name}.png").read_bytes()).astype(np.float64) / 255
    actual = decode_png(render_png(renderer, scene, load_builtin(mesh_name)).png).astype(np.float64) / 255
    everywhere = np.ones(actual.shape[:2])
    compare_float(f"golden-{name}", actual, everywhere, expected, everywhere, tol=2 / 255, fraction=0.995)


def test_golden_figures_differ_where_the_lecture_says() -> None:
    """m = 1, 3, 11: the highlight narrows as m grows (fewer near-peak pixels)."""
    bright = []
    for m in ("1", "3", "11"):
        image = decode_png((GOLDEN / f"highlight-m{m}.png").read_bytes()).astype(np.float64)
        peak = image.sum(axis=2).max()
        bright.append(int((image.sum(axis=2) > 0.9 * peak).sum()))
    assert bright[0] > bright[1] > bright[2]
