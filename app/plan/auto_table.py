"""The measured error table behind ``shading: "auto"`` (``app/plan/auto_table.json``, made by
``scripts/make_auto_table.py``): RMSE per mode against the analytic sphere, as functions of the
normal turn θ across a face, the light's angle from the view direction and the exponent m."""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from importlib import resources
from typing import Any

import numpy as np

DEFAULT_SAFETY = 1.25  # without a validated factor in the table
_on_change: list[Callable[[], None]] = []  # caches derived from the table (mesh features)

_override: dict[str, Any] | None = None


@functools.cache
def _shipped_table() -> dict[str, Any]:
    return json.loads(resources.files("app.plan").joinpath("auto_table.json").read_text())


def load_table() -> dict[str, Any]:
    return _override if _override is not None else _shipped_table()


def use_table(table: dict[str, Any] | None) -> None:
    """Predict from ``table`` instead of the shipped one (None: back to it); for the table script."""
    global _override
    _override = table
    for clear in _on_change:
        clear()


def safety(mode: str) -> float:
    """A mode qualifies when safety(mode) * its predicted RMSE <= the budget. The factors are
    measured by ``scripts/make_auto_table.py`` on meshes neither in the table nor in the tests."""
    return float(load_table().get("safety", {}).get(mode, DEFAULT_SAFETY))



def _extrapolated(theta: np.ndarray, grid: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Piecewise linear in θ through (0, 0) and the grid; proportional beyond the last point."""
    inside = np.interp(theta, grid, values)
    beyond = values[-1] * theta / grid[-1]
    return np.where(theta > grid[-1], beyond, inside)


def angle_weights(angles: np.ndarray, amplitudes: np.ndarray) -> np.ndarray:
    """Summed amplitude of the lights at each of the table's light angles (linear interpolation
    between neighbouring angles, clamped at the ends), so that Σ_lights amp·E(angle) = Σ_k w_k E_k."""
    grid = np.asarray(load_table()["light_angle"], dtype=np.float64)
    weights = np.zeros(len(grid))
    for angle, amp in zip(np.clip(angles, grid[0], grid[-1]), amplitudes, strict=True):
        k = min(int(np.searchsorted(grid, angle, side="right")) - 1, len(grid) - 2)
        t = (angle - grid[k]) / (grid[k + 1] - grid[k])
        weights[k] += amp * (1.0 - t)
        weights[k + 1] += amp * t
    return weights


def diffuse_error(mode: str, theta: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Σ_k weights[k] · (RMSE per unit Kd·Od·Ip of ``mode`` at normal turn θ, light angle k)."""
    t = load_table()
    grid = np.asarray(t["theta"])
    rows = np.asarray(t["diffuse"][mode])  # (angle, theta)
    return sum(
        (w * _extrapolated(theta, grid, row) for w, row in zip(weights, rows, strict=True) if w),
        np.zeros_like(theta),
    )


def specular_error(mode: str, theta: np.ndarray, m: float, weights: np.ndarray) -> np.ndarray:
    """Like diffuse_error, per unit Ks·Os·Ip, for specular exponent m (interpolated in log(1 + m))."""
    t = load_table()
    grid, grid_m = np.asarray(t["theta"]), np.log1p(np.asarray(t["m"], dtype=np.float64))
    x = math.log1p(min(max(m, 0.0), float(t["m"][-1])))
    out = np.zeros_like(theta)
    for w, table in zip(weights, np.asarray(t["specular"][mode]), strict=True):  # table: (theta, m)
        if w:
            at_m = np.array([np.interp(x, grid_m, row) for row in table])
            out += w * _extrapolated(theta, grid, at_m)
    return out


