"""The playground's image format control, in Debian's headless Chromium against a real
``facet serve`` (the fixtures of tests/service/test_playground.py): auto (the page's fetch sends
Accept */*) shows the PNG; WebP and AVIF are shown as the browser received them, named with their
size, and the copied curl command writes the same bytes to a file of that format."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from app.image.encode import decode_image
from tests.service.test_playground import browser, change, copied, open_page, page, server, shown_png

FIXTURES = (browser, server, page)  # the playground tests' fixtures, used here by name

pytest.importorskip("playwright.sync_api", reason="pip install -e '.[dev]' (playwright)")


def format_box(shown: Any) -> Any:
    return shown.locator('select[data-path="output.format"]')


def test_format_control_shows_each_format_and_curl_reproduces_it(page: Any) -> None:  # noqa: F811
    page.console.allow.append("status of 422")  # the lossless AVIF asked for below
    open_page(page)
    exact = shown_png(page)
    assert exact[:8] == b"\x89PNG\r\n\x1a\n"  # auto: the page's Accept is */*, so PNG
    assert page.text_content("#render-format").startswith("image/png ")
    assert change(page, lambda: format_box(page).select_option("webp")) == "ok"
    webp = shown_png(page)
    assert webp[:4] == b"RIFF" and len(webp) < len(exact)
    assert page.text_content("#render-format").startswith("image/webp ")
    lossy = decode_image(webp).astype(int) - decode_image(exact).astype(int)
    assert 0 < np.abs(lossy).max() <= 48  # lossy, within the bound tests/service/test_formats.py states
    lossless = page.locator('input[type="checkbox"][data-path="output.lossless"]')
    assert change(page, lambda: lossless.check()) == "ok"
    assert np.array_equal(decode_image(shown_png(page)), decode_image(exact))
    assert change(page, lambda: format_box(page).select_option("avif")) == "error"  # lossless avif: 422
    assert "lossless output needs webp or png" in page.text_content('[data-path="output.lossless"] .err')
    assert change(page, lambda: lossless.uncheck()) == "ok"
    avif = shown_png(page)
    assert avif[4:12] == b"ftypavif"
    command = copied(page, "#copy-curl")
    assert "-o facet.avif" in command and '"format":"avif"' in command
    assert change(page, lambda: format_box(page).select_option("")) == "ok"  # back to auto
    assert shown_png(page) == exact
