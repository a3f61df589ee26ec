"""The Python API's image knows its format: ``render(..., format=...)`` gives the file in that
format with its media type, ``.png`` is always a PNG of the same pixels, ``save`` writes the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from app import render
from app.common.errors import UsageError
from app.image.encode import decode_image

SMALL = {"size": (48, 32), "samples": 1}


@pytest.mark.parametrize(("image_format", "media_type", "magic"), [
    ("png", "image/png", b"\x89PNG"), ("webp", "image/webp", b"RIFF"), ("avif", "image/avif", b"ftypavif"),
    ("jpeg", "image/jpeg", b"\xff\xd8\xff"),
])
def test_render_in_each_format(tmp_path: Path, image_format: str, media_type: str, magic: bytes) -> None:
    result = render("teapot", format=image_format, **SMALL)
    assert (result.format, result.media_type) == (image_format, media_type)
    assert magic in result.data[:12]
    assert result.to_pil().size == (48, 32)
    assert result.png[:4] == b"\x89PNG" and np.array_equal(decode_image(result.png), result.pixels)
    saved = result.save(tmp_path / f"teapot.{image_format}")
    assert saved.read_bytes() == result.data


def test_default_is_png_and_bad_combinations_name_the_field() -> None:
    assert render("cube", **SMALL).format == "png"
    lossless = render("cube", format="webp", lossless=True, **SMALL)
    assert np.array_equal(decode_image(lossless.data), lossless.pixels)
    with pytest.raises(UsageError) as caught:
        render("cube", format="jpeg", transparent=True, **SMALL)
    assert caught.value.field == "output.format"
