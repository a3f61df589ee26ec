"""Image formats over HTTP, against a real ``facet serve``: the Accept header picks AVIF, WebP or
PNG (by q-values; */* and no header: PNG), ``output.format`` overrides it, ``Vary: Accept`` is on
every answer whose format Accept chose (200, 304 and 406), the ETag differs per format, and each
format decodes to the PNG's picture within the lossy error stated in docs/speed-accuracy.md
(lossless WebP: identical)."""

from __future__ import annotations

import numpy as np
import pytest

from app.image.encode import decode_image
from app.scene import Output
from app.service.negotiate import negotiate, parse_accept
from tests.server import Server

QUERY = {"width": "96", "height": "80", "samples": "2", "m": "20"}
URL = "/v1/render/teapot"
BROWSER = "image/avif,image/webp,image/apng,image/svg+xml,image/*,*/*;q=0.8"  # Chrome's <img> Accept
# the most a lossy format at its default quality may move a pixel, and the RMSE it may add, in
# 8-bit levels (measured on renders: docs/speed-accuracy.md; margin about 2x over the worst seen)
LOSSY_MAX, LOSSY_RMSE = 48, 3.0


@pytest.fixture(scope="module")
def server():
    with Server({"FACET_WORKERS": "1"}) as running:
        yield running


@pytest.fixture(scope="module")
def client(server):
    with server.client() as c:
        yield c


def get(client, accept: str | None, **query: str):
    headers = {} if accept is None else {"Accept": accept}
    request = client.build_request("GET", URL, params={**QUERY, **query}, headers=headers)
    if accept is None:
        del request.headers["accept"]  # httpx sends */* by default: this request has no Accept at all
    return client.send(request)


@pytest.fixture(scope="module")
def png_pixels(client) -> np.ndarray:
    response = get(client, None)
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    return decode_image(response.content)


@pytest.mark.parametrize(
    ("accept", "media_type"),
    [
        ("image/avif,image/webp,*/*", "image/avif"),
        ("image/webp,*/*", "image/webp"),
        (None, "image/png"),
        ("*/*", "image/png"),
        ("image/*", "image/png"),
        (BROWSER, "image/avif"),
        ("image/avif;q=0.5,image/webp;q=0.8,image/png;q=0.1", "image/webp"),
        ("image/png,image/webp;q=0.9", "image/png"),
        ("image/jpeg", "image/jpeg"),
        ("image/avif;q=0,*/*", "image/png"),
    ],
)
def test_accept_picks_the_format_and_it_decodes_to_the_png_picture(client, png_pixels, accept, media_type):
    response = get(client, accept)
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == media_type
    assert response.headers["vary"] == "Accept"
    pixels = decode_image(response.content)
    assert pixels.shape == png_pixels.shape
    error = pixels.astype(np.int16) - png_pixels.astype(np.int16)
    if media_type == "image/png":
        assert not error.any()
    else:
        assert np.abs(error).max() <= LOSSY_MAX
        assert float(np.sqrt(np.mean(error.astype(np.float64) ** 2))) <= LOSSY_RMSE


def test_lossless_webp_is_the_png_picture_and_an_explicit_format_does_not_vary(client, png_pixels):
    response = get(client, "image/png", format="webp", lossless="true")  # output.format beats Accept
    assert response.status_code == 200 and response.headers["content-type"] == "image/webp"
    assert "vary" not in response.headers
    assert np.array_equal(decode_image(response.content), png_pixels)


def test_etags_differ_per_format_and_304_keeps_vary(client):
    tags = {}
    for accept in ("image/avif", "image/webp", "image/png", "image/jpeg"):
        response = get(client, accept)
        assert response.status_code == 200
        tags[accept] = response.headers["etag"]
    assert len(set(tags.values())) == 4
    for accept, tag in tags.items():
        again = client.get(URL, params=QUERY, headers={"Accept": accept, "If-None-Match": tag})
        assert again.status_code == 304 and again.headers["etag"] == tag and again.headers["vary"] == "Accept"
    stale = {"Accept": "image/webp", "If-None-Match": tags["image/png"]}
    other = client.get(URL, params=QUERY, headers=stale)
    assert other.status_code == 200 and other.headers["content-type"] == "image/webp"


def test_post_and_sheet_negotiate_too(client):
    body = {"mesh": "cube", "scene": {"output": {"width": 32, "height": 32, "samples": 1}}}
    response = client.post("/v1/render", json=body, headers={"Accept": "image/webp,*/*"})
    assert response.status_code == 200 and response.headers["content-type"] == "image/webp"
    assert response.headers["vary"] == "Accept"
    sheet = {"mesh": "cube", "scene": body["scene"], "vary": {"field": "material.ks", "values": [0.1, 0.9]}}
    response = client.post("/v1/render/sheet", json=sheet, headers={"Accept": "image/avif,*/*"})
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "image/avif" and response.headers["vary"] == "Accept"
    assert decode_image(response.content).shape[:2] == (32, 32 + 4 + 32)  # two tiles, the 4-pixel gap


def test_16_bit_is_png_only_and_nothing_acceptable_is_406(client):
    response = get(client, "image/avif,image/webp,*/*", bits="16")
    assert response.status_code == 200 and response.headers["content-type"] == "image/png"
    refusals = (("text/html", {}), ("image/webp", {"bits": "16"}), ("image/jpeg", {"transparent": "true"}))
    for accept, query in refusals:
        refused = get(client, accept, **query)
        assert refused.status_code == 406, refused.text
        assert refused.headers["vary"] == "Accept"
        assert refused.json()["field"] == "accept" and "image/png" in refused.json()["message"]
    explicit = get(client, "*/*", bits="16", format="webp")
    assert explicit.status_code == 422 and explicit.json()["field"] == "format"
    assert "16-bit output needs format png" in explicit.json()["message"]


def test_head_answers_the_negotiated_headers_without_a_body(client):
    response = client.head(URL, params=QUERY, headers={"Accept": "image/webp"})
    assert response.status_code == 200 and response.content == b""
    assert response.headers["content-type"] == "image/webp" and response.headers["vary"] == "Accept"


def test_parse_accept_reads_q_values_and_ignores_parameters():
    assert parse_accept("image/WebP;q=0.5, */*;q=0.1, image/png;level=1, x/y;q=oops") == {
        "image/webp": 0.5, "*/*": 0.1, "image/png": 1.0, "x/y": 0.0}
    assert negotiate("image/webp;q=0.9,*/*", Output()) == "png"  # q decides before naming
    assert negotiate("image/webp;q=nan,image/png;q=0.2", Output()) == "png"
    assert negotiate("", Output()) == "png"
