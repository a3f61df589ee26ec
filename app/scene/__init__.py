"""The request contract: inert, validated scene data (pydantic, extra="forbid"), and the flag and
query overrides that the CLI and the HTTP service apply to it."""

from app.scene.contract import (
    Camera,
    DepthCue,
    DirectionalLight,
    Light,
    Material,
    Normals,
    Output,
    PartMaterial,
    PointLight,
    Scene,
    parse_scene,
)
from app.scene.overrides import (
    ALIASES,
    DOTTED_PATH,
    apply_overrides,
    build_scene,
    deep_merge,
    nested,
    parse_light,
    parse_size,
    validation_message,
)

__all__ = [
    "ALIASES", "DOTTED_PATH", "Camera", "DepthCue", "DirectionalLight", "Light", "Material", "Normals",
    "Output", "PartMaterial", "PointLight", "Scene", "apply_overrides", "build_scene", "deep_merge", "nested",
    "parse_light",
    "parse_scene", "parse_size", "validation_message",
]
