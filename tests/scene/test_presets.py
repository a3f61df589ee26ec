"""The studio preset: it fills what a request leaves out, and what is given wins (mappings and
models alike)."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from app.scene import Camera, Material, Output, Scene
from app.scene.presets import ISO_AZIMUTH, ISO_ELEVATION, STUDIO_AMBIENT, STUDIO_LIGHTS


def test_studio_fills_the_rig_the_view_and_the_look() -> None:
    scene = Scene(preset="studio")
    assert [light.direction for light in scene.lights] == [tuple(s["direction"]) for s in STUDIO_LIGHTS]
    assert scene.ambient == tuple(STUDIO_AMBIENT)
    assert (scene.output.tone, scene.output.srgb) == ("fit", True)
    assert (scene.camera.azimuth, scene.camera.elevation) == (ISO_AZIMUTH, ISO_ELEVATION)
    assert ISO_ELEVATION == pytest.approx(35.2644, abs=1e-4)
    plain = Scene()
    assert (plain.output.tone, plain.output.srgb, len(plain.lights)) == ("clamp", False, 1)


def test_nothing_clips_with_the_default_material() -> None:
    """The docstring's bound: Ia·Ka·Od + Σ Ip·(Kd·Od + Ks·Os) stays under 1 per channel."""
    m = Material()
    scene = Scene(preset="studio")
    od, os_ = np.asarray(m.diffuse_color), np.asarray(m.specular_color)
    bound = np.asarray(scene.ambient) * m.ka * od + sum(
        np.asarray(light.color) * (m.kd * od + m.ks * os_) for light in scene.lights
    )
    assert (bound < 1.0).all()


@pytest.mark.parametrize("as_model", [False, True])
def test_given_fields_win_and_the_rest_is_the_presets(as_model: bool) -> None:
    output = Output(width=96, tone="clamp") if as_model else {"width": 96, "tone": "clamp"}
    camera = Camera(azimuth=10.0) if as_model else {"azimuth": 10.0}
    scene = Scene(preset="studio", output=output, camera=camera, ambient=(0.5, 0.5, 0.5))
    assert (scene.output.width, scene.output.tone, scene.output.srgb) == (96, "clamp", True)
    assert (scene.camera.azimuth, scene.camera.elevation) == (10.0, ISO_ELEVATION)
    assert scene.ambient == (0.5, 0.5, 0.5) and len(scene.lights) == len(STUDIO_LIGHTS)


@pytest.mark.parametrize("bad", [5, "x", [1, 2]])
def test_a_malformed_output_is_still_a_validation_error(bad) -> None:
    with pytest.raises(ValidationError, match="output"):
        Scene.model_validate({"preset": "studio", "output": bad})
