"""The uniforms of a draw: the resolved lighting and the view matrices as GL values."""

from __future__ import annotations

from typing import Any

import numpy as np

from app.plan import Lighting


def uniform_values(lighting: Lighting, mvp: np.ndarray, view: np.ndarray) -> dict[str, Any]:
    """The uniforms of every variant (a program ignores those its variant does not use)."""
    return {
        "u_mvp": tuple(mvp.T.astype(np.float32).ravel()),
        "u_view": tuple(view.T.astype(np.float32).ravel()),
        "u_num_directional": len(lighting.directions),
        "u_num_point": len(lighting.positions),
        "u_ambient_term": tuple(lighting.ambient_term),
        "u_diffuse_color": tuple(lighting.diffuse_color),
        "u_specular_color": tuple(lighting.specular_color),
        "u_m": lighting.m,
        "u_eye": tuple(lighting.eye),
        "u_view_dir": tuple(lighting.view_dir),
        "u_distance_scale": lighting.distance_scale,
        "u_cue_color": tuple(lighting.cue_color) if lighting.cue_color is not None else (0.0, 0.0, 0.0),
        "u_cue_depth": lighting.cue_depth,
        "u_cue_s": lighting.cue_s,
        "u_uber_flags": int(
            lighting.specular | (lighting.specular_model == "blinn") << 1 | lighting.viewer_local << 2
        ),
    }
