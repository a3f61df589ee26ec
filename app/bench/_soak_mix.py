"""The request mix of ``facet bench soak``: valid renders (GET of built-ins at varied sizes and
shadings, conditional GETs, multipart uploads) and hostile requests (the hostile-mesh corpus of
tests/hostile when the source tree is there, plus malformed, unknown and over-limit requests), each
with the answer it must get; and the check of an answer (a valid request's PNG must decode to the
size it asked for)."""

from __future__ import annotations

import io
import json
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from PIL import Image

CORPUS = Path(__file__).resolve().parents[2] / "tests" / "hostile"
SMALL = ("cube", "icosphere1", "icosphere2", "apex", "sheet", "bump", "teapot")
SHADINGS = ("flat", "gouraud", "phong", "auto")


@dataclass
class Request:
    kind: str  # a label for the report
    method: str
    path: str
    valid: bool  # a valid request must get 2xx/304; a hostile one a 4xx
    expect: tuple[int, ...]
    size: tuple[int, int] | None = None  # (width, height) of the PNG a valid render returns
    params: dict[str, Any] = field(default_factory=dict)
    json: Any = None
    files: dict[str, Any] | None = None
    headers: dict[str, str] = field(default_factory=dict)


def _stl(triangles: int) -> bytes:
    """A binary STL fan of ``triangles`` triangles (a valid, small upload)."""
    out = b"facet soak".ljust(80, b"\0") + struct.pack("<I", triangles)
    for i in range(triangles):
        out += (
            struct.pack("<12f", 0, 0, 1, 0, 0, 0, 1, i / triangles, 0, 1, (i + 1) / triangles, 0.2) + b"\0\0"
        )
    return out


def hostile_corpus() -> list[tuple[str, bytes, int]]:
    """(file name, bytes, expected status) of the committed corpus, if this is a source tree."""
    index = CORPUS / "expected.json"
    if not index.is_file():
        return []
    expected = json.loads(index.read_text())
    return [
        (n, (CORPUS / n).read_bytes(), e["status"]) for n, e in sorted(expected.items()) if not e["generated"]
    ]


def build_mix() -> list[Request]:
    """One cycle of the mix; the soak walks it round and round."""
    mix: list[Request] = []
    for i, mesh in enumerate(SMALL * 4):
        w, h = 24 + 8 * (i % 6), 24 + 8 * (i % 4)
        params = {
            "width": w,
            "height": h,
            "samples": 1 + i % 2,
            "shading": SHADINGS[i % 4],
            "ks": 0.1 * (i % 5),
        }
        mix.append(Request("get", "GET", f"/v1/render/{mesh}", True, (200,), (w, h), params))
    mix.append(
        Request(
            "etag",
            "GET",
            "/v1/render/cube",
            True,
            (200, 304),
            (32, 32),
            {"width": 32, "height": 32},
            headers={"If-None-Match": "*"},
        )
    )
    for n in (4, 40, 400):
        scene = json.dumps({"output": {"width": 40, "height": 30, "samples": 1}})
        mix.append(
            Request(
                "upload",
                "POST",
                "/v1/render",
                True,
                (200,),
                (40, 30),
                files={"mesh": (f"fan{n}.stl", _stl(n)), "scene": (None, scene)},
            )
        )
    mix.append(
        Request(
            "json",
            "POST",
            "/v1/render",
            True,
            (200,),
            (36, 36),
            json={"mesh": "icosphere2", "scene": {"output": {"width": 36, "height": 36, "samples": 1}}},
        )
    )
    mix += [
        Request(
            "bad-json", "POST", "/v1/render", False, (422,), json={"mesh": "cube", "scene": {"ambient": "x"}}
        ),
        Request("unknown-mesh", "GET", "/v1/render/..%2Fetc%2Fpasswd", False, (404,)),
        Request(
            "too-many-pixels", "GET", "/v1/render/cube", False, (422,), params={"width": 8192, "height": 8192}
        ),
        Request("nan", "GET", "/v1/render/cube", False, (422,), params={"ka": "NaN"}),
        Request("content-type", "POST", "/v1/render", False, (415,), headers={"Content-Type": "text/plain"}),
        Request("unknown-field", "POST", "/v1/render", False, (422,), json={"mesh": "cube", "x": 1}),
    ]
    for name, data, status in hostile_corpus():
        mix.append(
            Request("hostile-file", "POST", "/v1/render", False, (status,), files={"mesh": (name, data)})
        )
    return mix


def check(request: Request, status: int, content_type: str, body: bytes) -> str | None:
    """None if the answer is right, else the kind of error for the report."""
    if status >= 500:
        return "5xx-on-valid" if request.valid else "5xx-on-hostile"
    if status not in request.expect:
        return f"unexpected-{status}"
    if status == 200 and request.size is not None:
        if content_type != "image/png":
            return "corrupt"
        try:
            image = Image.open(io.BytesIO(body))
            image.load()
        except Exception:
            return "corrupt"
        if image.size != request.size:
            return "corrupt"
    elif status >= 400 and not content_type.startswith("application/json"):
        return "error-not-json"
    return None
