"""Image comparison with stated tolerances; a failing comparison writes actual, expected and
diff images under tests/_failures/ so the failure can be looked at."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

FAILURES = Path(__file__).parent / "_failures"
LEVEL = 1.0 / 255.0
RECORDED: list[dict] = []  # every comparison's statistics (conftest writes them on request)


def _save(name: str, kind: str, rgb: np.ndarray) -> Path:
    FAILURES.mkdir(exist_ok=True)
    path = FAILURES / f"{name}.{kind}.png"
    Image.fromarray(np.clip(np.rint(rgb * 255), 0, 255).astype(np.uint8)).save(path)
    return path


def compare_float(
    name: str,
    actual: np.ndarray,
    actual_alpha: np.ndarray,
    expected: np.ndarray,
    expected_alpha: np.ndarray,
    tol: float = 2 * LEVEL,
    fraction: float = 0.995,
) -> dict[str, float]:
    """Assert |actual - expected| <= tol (per channel) on >= fraction of pixels covered in both.

    Returns the statistics (also on success) so callers can report the worst error.
    """
    actual = np.asarray(actual, dtype=np.float64)
    expected = np.asarray(expected, dtype=np.float64)
    assert actual.shape == expected.shape, f"{name}: shape {actual.shape} != {expected.shape}"
    both = (actual_alpha > 0) & (expected_alpha > 0)
    assert both.sum() > 0, f"{name}: no pixel covered in both images"
    error = np.abs(actual - expected).max(axis=2)
    within = float((error[both] <= tol).mean())
    stats = {
        "within": within,
        "max": float(error[both].max()),
        "rmse": float(np.sqrt((error[both] ** 2).mean())),
        "covered": int(both.sum()),
        "coverage_mismatch": int(((actual_alpha > 0) != (expected_alpha > 0)).sum()),
    }
    RECORDED.append({"name": name, **stats})
    if within < fraction:
        _save(name, "actual", actual)
        _save(name, "expected", expected)
        _save(name, "diff", np.clip(np.abs(actual - expected) * 10, 0, 1))
        raise AssertionError(
            f"{name}: only {within:.4%} of {stats['covered']} pixels within {tol * 255:.1f}/255 "
            f"(need {fraction:.1%}); max error {stats['max'] * 255:.2f}/255; images in {FAILURES}"
        )
    return stats
