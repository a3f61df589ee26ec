"""Named scene presets: a preset fills the fields a request leaves out; what is given wins.

``studio``: a key/fill/rim light rig from the isometric view (azimuth 45°, elevation 35.26°), for
thumbnails that read well on their own. The light intensities sum to 1 and the ambient light is
0.35, so that with the default material (Ka 0.15, Kd 0.7, Ks 0.3, Od 0.8, Os 1) even the bound of
every light peaking on one point, Ia·Ka·Od + Σ Ip·(Kd·Od + Ks·Os) = 0.042 + 0.86, stays under 1.
Files bring their own materials (an MTL's ``Ka 1 Kd 1`` is common), so the preset's tone is
``fit`` (unless the request names a tone): the coefficients are scaled so that this bound is 1
for whatever material the file has, and nothing clips. And it encodes the image with the sRGB
curve: files give their colours in sRGB (Facet lights in linear RGB, app/mesh/parsed.py), so a
part shows the colour its author picked. The lecture's look (one light, the scene's own view,
tone clamp, linear output) is the default, with no preset.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

ISO_AZIMUTH = 45.0
ISO_ELEVATION = math.degrees(math.atan(1.0 / math.sqrt(2.0)))  # 35.26 degrees: the true isometric view

# directions point from the surface towards the light, in the normalised object space (+Y up)
STUDIO_LIGHTS: list[dict[str, Any]] = [
    {"type": "directional", "direction": [0.2, 0.7, 1.0], "color": [0.6, 0.6, 0.6]},  # key: above, front
    {"type": "directional", "direction": [1.0, 0.1, 0.3], "color": [0.25, 0.25, 0.27]},  # fill: side
    {"type": "directional", "direction": [-0.6, 0.5, -1.0], "color": [0.15, 0.15, 0.15]},  # rim: behind
]
STUDIO_AMBIENT = [0.25, 0.25, 0.25]  # Ia: a soft floor so that the unlit side keeps its shape

PRESETS = ("studio",)


def apply_preset(data: Any) -> Any:
    """Scene data with its preset's defaults filled in (data without a preset is returned as is)."""
    if not isinstance(data, dict) or data.get("preset") != "studio":
        return data
    out = dict(data)
    out.setdefault("lights", [dict(light) for light in STUDIO_LIGHTS])
    out.setdefault("ambient", list(STUDIO_AMBIENT))
    for key, defaults in (("output", {"tone": "fit", "srgb": True}),
                          ("camera", {"azimuth": ISO_AZIMUTH, "elevation": ISO_ELEVATION})):
        given = _given(out.get(key))
        if given is not None:  # anything else is left for validation to refuse
            out[key] = {**defaults, **given}
    return out


def _given(value: Any) -> dict[str, Any] | None:
    """The fields a request gave: a mapping's keys, or a model's explicitly set fields (an
    ``Output(width=128)`` keeps the preset's tone and sRGB); None for a value of another kind."""
    if value is None:
        return {}
    if isinstance(value, Mapping):
        return dict(value)
    fields_set = getattr(value, "model_fields_set", None)
    if isinstance(fields_set, set):
        return {name: getattr(value, name) for name in fields_set}
    return None
