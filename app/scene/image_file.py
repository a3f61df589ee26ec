"""The image-file fields of ``Output`` (app/scene/contract.py): ``format``, ``quality`` and
``lossless``, and the checks that a format can hold the output (declared after ``bits`` and
``transparent``, so each check names the field at fault: ``output.format``...)."""

from __future__ import annotations

from typing import Literal, get_args

from pydantic import Field, ValidationInfo

from app.settings import IMAGE_FORMATS, LOSSY_QUALITY

ImageFormat = Literal["png", "webp", "avif", "jpeg"]
assert get_args(ImageFormat) == IMAGE_FORMATS  # the one list of formats (app.settings) and this type agree

FORMAT = Field(
    None,
    description="the image file: png (lossless, 8 or 16 bits), webp (lossy, or lossless with lossless=true), "
    "avif or jpeg (lossy, 8 bits; jpeg has no alpha channel); null: PNG, except over HTTP, where the Accept "
    "header picks (AVIF, then WebP, then PNG)",
)
QUALITY = Field(
    None,
    ge=1,
    le=100,
    description="the lossy formats' quality, 1-100; null: "
    + ", ".join(f"{name} {quality}" for name, quality in LOSSY_QUALITY.items()),
)
LOSSLESS = Field(False, description="webp: lossless (the same pixels as the PNG); png is always lossless")


def format_holds_output(value: str | None, info: ValidationInfo) -> str | None:
    """Only PNG holds 16 bits; JPEG has no alpha channel."""
    if value not in (None, "png") and info.data.get("bits") == 16:
        raise ValueError(f"{value} holds 8 bits per channel: 16-bit output needs format png")
    if value == "jpeg" and info.data.get("transparent"):
        raise ValueError("jpeg has no alpha channel: transparent output needs png, webp or avif")
    return value


def quality_is_lossy(value: int | None, info: ValidationInfo) -> int | None:
    if value is not None and info.data.get("format") == "png":
        raise ValueError("png is lossless: quality applies to webp, avif and jpeg")
    return value


def lossless_is_webp(value: bool, info: ValidationInfo) -> bool:
    if value and info.data.get("format") in ("avif", "jpeg"):
        raise ValueError(f"{info.data['format']} is lossy here: lossless output needs webp or png")
    return value
