"""The validating floor's input: a pydantic model of the size of Facet's scene (DESIGN §6).

``bench/floor.py --validate`` parses its scene (JSON, Facet's own field names) into
:class:`FloorScene` before it renders, so the floor pays what Facet pays for its contract at
start-up: importing pydantic, building the core schema of every model, validating one document.
The size matches ``app.scene.Scene`` as counted on 2026-12-17 (tests/bench/test_floor_validate.py
keeps it so): 9 models, 64 fields, one level of nested models (plus a discriminated union of
lights in a list and a dict of part materials), 3 field validators and 6 model validators, every
model frozen with unknown fields refused and no inf/NaN. Only pydantic here: this module must not
import Facet (the floor is what Facet is measured against).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

Unit = Annotated[float, Field(ge=0.0, le=1.0)]
Positive = Annotated[float, Field(ge=0.0, le=1e30)]
Coordinate = Annotated[float, Field(ge=-1e15, le=1e15)]
RGB = tuple[Unit, Unit, Unit]
Power = tuple[Positive, Positive, Positive]
Point = tuple[Coordinate, Coordinate, Coordinate]
Exponent = Annotated[float, Field(ge=0.0, le=10_000.0)]
LOSSY = ("jpeg", "webp")


def _length(v: Point) -> float:
    return sum(c * c for c in v) ** 0.5


class Strict(BaseModel):
    """Frozen, unknown fields refused, inf/NaN refused (as Facet's models)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class Surface(Strict):
    ka: Unit = 0.15
    kd: Unit = 0.7
    ks: Unit = 0.3
    m: Exponent = 11.0
    diffuse_color: RGB = (0.8, 0.8, 0.8)
    specular_color: RGB = (1.0, 1.0, 1.0)
    source: Literal["file", "scene"] = "file"


class PartSurface(Strict):
    ka: Unit | None = None
    kd: Unit | None = None
    ks: Unit | None = None
    m: Exponent | None = None
    diffuse_color: RGB | None = None
    specular_color: RGB | None = None


class Sun(Strict):
    type: Literal["directional"] = "directional"
    direction: Point = (-0.4, 0.6, 0.7)
    color: Power = (1.0, 1.0, 1.0)

    @model_validator(mode="after")
    def _direction_is_a_direction(self) -> Sun:
        if _length(self.direction) <= 0.0:
            raise ValueError("direction must be a non-zero vector")
        return self


class Bulb(Strict):
    type: Literal["point"] = "point"
    position: Point = (2.0, 2.0, 2.0)
    color: Power = (1.0, 1.0, 1.0)
    attenuation: Power = (1.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _attenuates(self) -> Bulb:
        if max(self.attenuation) <= 0.0:
            raise ValueError("attenuation must not be all zero")
        return self


class View(Strict):
    azimuth: float = Field(30.0, ge=-3600, le=3600)
    elevation: float = Field(20.0, ge=-90, le=90)
    fov: float = Field(35.0, gt=0.0, lt=179.0)
    projection: Literal["perspective", "orthographic"] = "perspective"
    zoom: float = Field(1.0, gt=1e-6, le=1e9)
    eye: Point | None = None
    target: Point | None = None
    up: Point = (0.0, 1.0, 0.0)

    @model_validator(mode="after")
    def _up_is_not_the_view(self) -> View:
        if _length(self.up) <= 0.0:
            raise ValueError("up must be a non-zero vector")
        if self.eye is not None:
            towards = [e - t for e, t in zip(self.eye, self.target or (0.0, 0.0, 0.0), strict=True)]
            if _length((towards[0], towards[1], towards[2])) <= 0.0:
                raise ValueError("eye must differ from target")
        return self


class Image(Strict):
    width: int = Field(256, ge=1, le=8192)
    height: int = Field(256, ge=1, le=8192)
    background: RGB = (0.0, 0.0, 0.0)
    transparent: bool = False
    samples: int = Field(4, ge=1, le=16)
    tone: Literal["clamp", "normalize", "log", "fit"] = "clamp"
    log_k: float = Field(9.0, gt=0.0, le=1e6)
    log_white: float | Literal["max"] = "max"
    bits: Literal[8, 16] = 8
    srgb: bool = False
    precision: Literal["auto", "unorm8", "float16", "float32"] = "auto"
    format: Literal["png", "jpeg", "webp", "tiff", "exr"] = "png"
    quality: int | None = Field(None, ge=1, le=100)
    lossless: bool | None = None

    @field_validator("format")
    @classmethod
    def _known_format(cls, value: str) -> str:
        return value.lower()

    @field_validator("quality")
    @classmethod
    def _quality_needs_lossy(cls, value: int | None, info: Any) -> int | None:
        if value is not None and info.data.get("format") not in LOSSY:
            raise ValueError("quality is for jpeg and webp only")
        return value

    @field_validator("lossless")
    @classmethod
    def _lossless_needs_webp(cls, value: bool | None, info: Any) -> bool | None:
        if value is not None and info.data.get("format") != "webp":
            raise ValueError("lossless is for webp only")
        return value

    @model_validator(mode="after")
    def _fits(self) -> Image:
        if self.width * self.height > 8192 * 8192:
            raise ValueError("width*height too large")
        if self.precision == "unorm8" and (self.bits != 8 or self.transparent):
            raise ValueError("precision unorm8 needs 8 bits and no alpha")
        return self


class Fog(Strict):
    color: Power = (0.0, 0.0, 0.0)
    s_front: Unit = 1.0
    s_back: Unit = 0.2
    front: float = Field(0.0, ge=-1e3, le=1e3)
    back: float = Field(1.0, ge=-1e3, le=1e3)

    @model_validator(mode="after")
    def _ordered(self) -> Fog:
        if self.back <= self.front:
            raise ValueError("back must be greater than front")
        return self


class Smoothing(Strict):
    weighting: Literal["mean", "area", "angle"] = "mean"
    crease_angle: float | None = Field(43.0, gt=0.0, le=180.0)
    recompute: bool = False


Lamp = Annotated[Sun | Bulb, Field(discriminator="type")]
PartName = Annotated[str, Field(min_length=1, max_length=200)]


class FloorScene(Strict):
    """Everything about a render except the mesh (the floor uses material, first light, output)."""

    material: Surface = Surface()
    ambient: Power = (1.0, 1.0, 1.0)
    lights: list[Lamp] = Field(default_factory=lambda: [Sun()], max_length=64)
    camera: View = View()
    output: Image = Image()
    shading: Literal["flat", "gouraud", "phong", "auto"] = "phong"
    error_budget: float = Field(1.0, gt=0.0, le=255.0)
    specular_model: Literal["phong", "blinn"] = "phong"
    viewer: Literal["local", "infinite"] = "local"
    depth_cue: Fog | None = None
    normals: Smoothing = Smoothing()
    coordinates: Literal["normalized", "mesh"] = "normalized"
    parts: dict[PartName, PartSurface] = Field(default_factory=dict, max_length=256)
    preset: Literal["studio"] | None = None

    @model_validator(mode="before")
    @classmethod
    def _no_preset_rig(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("preset") == "studio":
            raise ValueError("the floor draws one light: preset studio is not drawn")
        return data


MODELS = (FloorScene, Surface, PartSurface, Sun, Bulb, View, Image, Fog, Smoothing)


def scene_for(size: int, azimuth: float = 45.0, elevation: float = 35.26) -> dict[str, Any]:
    """The JSON document ``facet render --size N --azimuth A --elevation E`` builds (defaults
    left out, as a client would send them)."""
    return {"camera": {"azimuth": azimuth, "elevation": elevation},
            "output": {"width": size, "height": size}}
