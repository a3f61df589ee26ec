"""The request contract: inert, validated scene data (pydantic, extra="forbid").

Conventions
- Colours are linear RGB triples. Reflectances and surface colours lie in [0, 1]; light colours
  (intensities) are >= 0 and may exceed 1.
- Coordinates are right-handed, +Y up. With ``coordinates="normalized"`` (the default) positions
  are given in the *normalised object space*: the mesh recentred on its bounding-sphere centre and
  scaled to radius 1. With ``coordinates="mesh"`` they are in the mesh file's own units, and point
  light distances for attenuation are measured in those units too.
- Angles are degrees.
- A directional light's ``direction`` points from the surface *towards* the light (the lecture's L).

The same models back the CLI, the HTTP API and the batch tool; ``facet schema`` prints them.
"""

from __future__ import annotations

import hashlib
import json
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from app.scene.image_file import (
    FORMAT,
    LOSSLESS,
    QUALITY,
    ImageFormat,
    format_holds_output,
    lossless_is_webp,
    quality_is_lossy,
)
from app.scene.presets import apply_preset
from app.settings import (
    DEFAULT_CREASE_ANGLE,
    MAX_EXPONENT,
    MAX_LIGHTS,
    MAX_PARTS,
    MAX_PIXELS,
    MAX_SAMPLES,
    MAX_SIDE,
)

Unit = Annotated[float, Field(ge=0.0, le=1.0)]
NonNegative = Annotated[float, Field(ge=0.0, le=1e30)]
Coordinate = Annotated[float, Field(ge=-1e15, le=1e15)]
Color = tuple[Unit, Unit, Unit]
Intensity = tuple[NonNegative, NonNegative, NonNegative]
Vec3 = tuple[Coordinate, Coordinate, Coordinate]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


def _nonzero(v: Vec3, what: str) -> Vec3:
    if sum(c * c for c in v) <= 0.0:
        raise ValueError(f"{what} must be a non-zero vector")
    return v


class Material(_Model):
    """Reflection coefficients of the surface (lecture: Ka, Kd, Ks, m, Od, Os)."""

    ka: Unit = Field(0.15, description="ambient reflection coefficient Ka")
    kd: Unit = Field(0.7, description="diffuse reflection coefficient Kd")
    ks: Unit = Field(0.3, description="specular reflection coefficient Ks")
    m: float = Field(
        11.0, ge=0.0, le=MAX_EXPONENT, description="specular exponent m (fractional allowed, 0 = cos^0 = 1)"
    )
    diffuse_color: Color = Field((0.8, 0.8, 0.8), description="object diffuse colour Od")
    specular_color: Color = Field((1.0, 1.0, 1.0), description="object specular colour Os")
    source: Literal["file", "scene"] = Field(
        "file",
        description="file: a mesh's own materials where its file has them (OBJ+MTL, glTF, PLY/OFF/STL/3MF "
        "colours), these values for everything the file leaves out; scene: these values everywhere",
    )


class PartMaterial(_Model):
    """An override of one part's material (by the part's name in the file): only the fields given
    replace the part's (the file's, or the scene material's where the file gives none)."""

    ka: Unit | None = None
    kd: Unit | None = None
    ks: Unit | None = None
    m: float | None = Field(None, ge=0.0, le=MAX_EXPONENT)
    diffuse_color: Color | None = None
    specular_color: Color | None = None


class DirectionalLight(_Model):
    """A light at infinity: constant L, no attenuation."""

    type: Literal["directional"] = "directional"
    direction: Vec3 = Field((-0.4, 0.6, 0.7), description="vector from the surface towards the light")
    color: Intensity = Field((1.0, 1.0, 1.0), description="light intensity Ip per channel")

    @model_validator(mode="after")
    def _check(self) -> DirectionalLight:
        _nonzero(self.direction, "direction")
        return self


class PointLight(_Model):
    """A light at a finite position, attenuated by f_att = min(1, 1/(c1 + c2 d + c3 d^2))."""

    type: Literal["point"] = "point"
    position: Vec3 = Field((2.0, 2.0, 2.0))
    color: Intensity = Field((1.0, 1.0, 1.0), description="light intensity Ip per channel")
    attenuation: Intensity = Field((1.0, 0.0, 0.0), description="(c1, c2, c3); not all zero")

    @model_validator(mode="after")
    def _check(self) -> PointLight:
        if max(self.attenuation) <= 0.0:
            raise ValueError("attenuation: c1, c2 and c3 must not all be zero")
        return self


Light = Annotated[DirectionalLight | PointLight, Field(discriminator="type")]


class Camera(_Model):
    """Where the viewer is. By default it orbits the bounding sphere and frames it."""

    azimuth: float = Field(30.0, ge=-3600, le=3600, description="degrees about +Y; 0 looks from +Z")
    elevation: float = Field(20.0, ge=-90, le=90, description="degrees above the XZ plane")
    fov: float = Field(35.0, gt=0.0, lt=179.0, description="vertical field of view, degrees")
    projection: Literal["perspective", "orthographic"] = "perspective"
    zoom: float = Field(1.0, gt=1e-6, le=1e9, description="> 1 zooms in on the target")
    eye: Vec3 | None = Field(None, description="explicit eye position; overrides azimuth/elevation")
    target: Vec3 | None = Field(None, description="look-at point (default: the bounding-sphere centre)")
    up: Vec3 = (0.0, 1.0, 0.0)

    @model_validator(mode="after")
    def _check(self) -> Camera:
        _nonzero(self.up, "up")
        if self.eye is not None:
            target = self.target or (0.0, 0.0, 0.0)
            d = [e - t for e, t in zip(self.eye, target, strict=True)]
            _nonzero((d[0], d[1], d[2]), "eye - target")
            norm = sum(c * c for c in d) ** 0.5
            cross = (
                d[1] * self.up[2] - d[2] * self.up[1],
                d[2] * self.up[0] - d[0] * self.up[2],
                d[0] * self.up[1] - d[1] * self.up[0],
            )
            up_norm = sum(c * c for c in self.up) ** 0.5
            if sum(c * c for c in cross) ** 0.5 <= 1e-9 * norm * up_norm:
                raise ValueError("up must not be parallel to the viewing direction")
        return self


class Output(_Model):
    """The image: size, background, anti-aliasing and the tone mapping of intensities > 1."""

    width: int = Field(256, ge=1, le=MAX_SIDE)
    height: int = Field(256, ge=1, le=MAX_SIDE)
    background: Color = (0.0, 0.0, 0.0)
    transparent: bool = Field(False, description="write an alpha channel; the background is transparent")
    samples: int = Field(4, ge=1, le=MAX_SAMPLES, description="MSAA samples per pixel")
    tone: Literal["clamp", "normalize", "log", "fit"] = Field(
        "clamp",
        description="clamp: min(I, 1); normalize: I / the image's maximum; log: log(1 + k I/W) / log(1 + k); "
        "fit: the coefficients scaled before drawing so that the largest intensity the scene can "
        "produce (an analytic bound per channel) is 1",
    )
    log_k: float = Field(9.0, gt=0.0, le=1e6, description="k of log(1 + k I/W) / log(1 + k)")
    log_white: float | Literal["max"] = Field(
        1.0, description="W, the intensity the log tone maps to 1 (> 0), or 'max': the image's maximum"
    )
    bits: Literal[8, 16] = 8
    srgb: bool = Field(False, description="encode the output with the sRGB transfer curve")
    precision: Literal["auto", "unorm8", "float16", "float32"] = Field(
        "auto",
        description="the framebuffer: auto picks the cheapest the output needs (unorm8 for tone clamp/fit "
        "and 8 bits, its sRGB8 form for sRGB output, float16 for normalize/log, float32 for 16 bits); "
        "unorm8 needs tone clamp or fit, 8 bits and no alpha channel",
    )

    format: ImageFormat | None = FORMAT
    quality: int | None = QUALITY
    lossless: bool = LOSSLESS
    _format_holds_output = field_validator("format")(format_holds_output)
    _quality_is_lossy = field_validator("quality")(quality_is_lossy)
    _lossless_is_webp = field_validator("lossless")(lossless_is_webp)

    @model_validator(mode="after")
    def _check(self) -> Output:
        if self.width * self.height > MAX_PIXELS:
            raise ValueError(f"width*height must be at most {MAX_PIXELS} pixels")
        if self.precision == "unorm8" and (
            self.tone not in ("clamp", "fit") or self.bits != 8 or self.transparent
        ):
            raise ValueError(
                "precision unorm8 needs tone clamp or fit, 8 bits and no alpha channel (transparent)"
            )
        if self.log_white != "max" and not 0.0 < self.log_white <= 1e30:
            raise ValueError("log_white must be > 0 (and at most 1e30) or 'max'")
        return self


class DepthCue(_Model):
    """Atmospheric attenuation I' = s I + (1 - s) I_dc, s linear in depth between front and back.

    front/back are positions in the depth range of the bounding sphere (0 = its nearest point,
    1 = its farthest); s is s_front in front of ``front``, s_back behind ``back``.
    """

    color: Intensity = Field((0.0, 0.0, 0.0), description="I_dc, the colour far objects fade to")
    s_front: Unit = 1.0
    s_back: Unit = 0.2
    front: float = Field(0.0, ge=-1e3, le=1e3)
    back: float = Field(1.0, ge=-1e3, le=1e3)

    @model_validator(mode="after")
    def _check(self) -> DepthCue:
        if self.back <= self.front:
            raise ValueError("back must be greater than front")
        return self


class Normals(_Model):
    """How vertex normals are obtained (Gouraud and Phong shading use them)."""

    weighting: Literal["mean", "area", "angle"] = Field(
        "mean", description="mean: the lecture's plain average of adjacent face normals"
    )
    crease_angle: float | None = Field(
        DEFAULT_CREASE_ANGLE,
        gt=0.0,
        le=180.0,
        description="degrees: a face averages only with the faces around a vertex within this angle of "
        "its own, so sharper edges stay hard (43: measured on CAD and organic meshes, "
        "docs/crease-angle.md); null: the lecture's plain average across every edge",
    )
    recompute: bool = Field(
        False, description="ignore normals stored in the file (they are used as they are otherwise)"
    )


def _default_lights() -> list[Light]:
    return [DirectionalLight()]


class Scene(_Model):
    """Everything about a render except the mesh itself."""

    material: Material = Material()
    ambient: Intensity = Field((1.0, 1.0, 1.0), description="ambient light Ia")
    lights: list[Light] = Field(default_factory=lambda: _default_lights(), max_length=MAX_LIGHTS)
    camera: Camera = Camera()
    output: Output = Output()
    shading: Literal["flat", "gouraud", "phong", "auto"] = "phong"
    error_budget: float = Field(1.0, gt=0.0, le=255.0, description="auto: allowed RMSE in 8-bit levels")
    specular_model: Literal["phong", "blinn"] = "phong"
    viewer: Literal["local", "infinite"] = "local"
    depth_cue: DepthCue | None = None
    normals: Normals = Normals()
    coordinates: Literal["normalized", "mesh"] = "normalized"
    parts: dict[Annotated[str, Field(min_length=1, max_length=200)], PartMaterial] = Field(
        default_factory=dict, max_length=MAX_PARTS,
        description="per-part material overrides by part name (facet info FILE lists the parts)",
    )
    preset: Literal["studio"] | None = Field(
        None,
        description="studio: a key/fill/rim light rig whose intensities cannot clip with the default "
        "material, seen from the isometric view; fields given explicitly win",
    )

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data: Any) -> Any:
        return apply_preset(data)

    def canonical_json(self) -> str:
        """Sorted, compact JSON of every field (defaults included): equal scenes, equal text."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))

    def digest(self) -> str:
        return hashlib.sha256(self.canonical_json().encode()).hexdigest()


def parse_scene(text: str | bytes) -> Scene:
    """Validate a JSON scene; raises pydantic.ValidationError naming the field at fault."""
    return Scene.model_validate_json(text)
