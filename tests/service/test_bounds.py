"""Bounds before work (issue 19), against a real server (``facet serve``, one worker, the default
limits): an oversized JSON body is refused on the stream before it is read or parsed, a sheet's
tiles are counted before any is expanded, the query string's JSON is depth- and size-bounded, and
names in headers never break a render.

How the bounds are measured, on the server's side:
- time: the access-log line of the request (``ms``: the edge middleware's own clock, from the
  request's head to its answer), found by the request id the test sends;
- memory: the API process's ``VmHWM`` (the kernel's peak resident set) after the request minus its
  ``VmRSS`` before it, the peak reset just before (``/proc/<pid>/clear_refs`` = 5); before the fix,
  4 MiB of ``vary.values`` took the process +900 MB and 8 MiB of ``lights`` +257 MiB;
- bytes: ``facet_http_body_bytes_total`` in /metrics, what the app received of the body.
"""

from __future__ import annotations

import json
import re
import time
import uuid
from pathlib import Path
from urllib.parse import unquote

import httpx
import pytest

from app.service.query import json_depth
from app.service.state import MAX_NOTES_HEADER, header_text
from app.settings import MAX_JSON_BYTES, MAX_JSON_DEPTH, MAX_QUERY_JSON_BYTES
from tests.server import Server

TIME_LIMIT_MS = 100.0  # the acceptance bound (issue 19); a refusal measures 1-10 ms here
RSS_LIMIT_MIB = 20.0  # the acceptance bound; a refusal on the stream reads the bound + STREAM_SLACK
# what the app may receive past the bound: uvicorn hands the app what it buffered (reading pauses
# at its 64 KiB high-water mark) plus the read in progress (16 KiB, app/service/http_guard.py)
STREAM_SLACK = 96 * 1024
OBJ = (b"mtllib parts.mtl\nv -1 -1 0\nv 1 -1 0\nv -1 1 0\nv 1 1 0\nusemtl red\nf 1 2 3\n"
       b"usemtl \xe2\x82\xacvil\nf 2 4 3\n")
MTL = b"newmtl red\nKd 1 0 0\n"  # defines red; the OBJ's other material name is nowhere
SMALL = {"output": {"width": 32, "height": 32, "samples": 1}}


@pytest.fixture(scope="module")
def server():
    with Server({"FACET_WORKERS": "1"}) as running:
        yield running


def status_kib(pid: int, field: str) -> int:
    match = re.search(rf"^{field}:\s+(\d+) kB", Path(f"/proc/{pid}/status").read_text(), re.M)
    assert match, field
    return int(match.group(1))


def body_bytes(server: Server) -> float:
    with server.client() as client:
        found = re.search(r"^facet_http_body_bytes_total ([0-9.e+]+)$", client.get("/metrics").text, re.M)
    assert found
    return float(found.group(1))


def access_line(server: Server, request_id: str) -> dict:
    """The server's access-log line of one request (it is written as the answer goes out)."""
    for _ in range(100):
        for line in server.log().splitlines():
            if line.startswith("{") and f'"id":"{request_id}"' in line:
                return dict(json.loads(line))
        time.sleep(0.02)
    raise AssertionError(f"no access-log line for {request_id}")


def zeros_sheet(size: int) -> bytes:
    head = b'{"mesh":"cube","vary":{"field":"material.m","values":['
    return head + b",".join([b"0"] * ((size - len(head)) // 2)) + b"]}}"


def lights_scene(size: int) -> bytes:
    light = b'{"type":"directional","direction":[0,0,1]}'
    return b'{"mesh":"cube","scene":{"lights":[' + b",".join([light] * (size // (len(light) + 1))) + b"]}}"


def empty_variations(size: int) -> bytes:
    return b'{"mesh":"cube","variations":[' + b",".join([b"{}"] * (size // 3)) + b"]}"


def chunks(body: bytes, size: int = 64 * 1024):
    for at in range(0, len(body), size):
        yield body[at : at + size]


def measured_post(server: Server, path: str, body: bytes, chunked: bool) -> tuple[int | None, dict, float]:
    """POST ``body`` as JSON; (status the client saw or None if the server closed first, the
    server's access-log line, the API process's peak RSS growth in MiB)."""
    assert server.proc is not None
    pid, request_id = server.proc.pid, uuid.uuid4().hex[:16]
    Path(f"/proc/{pid}/clear_refs").write_text("5")
    before = status_kib(pid, "VmRSS")
    headers = {"content-type": "application/json", "x-request-id": request_id}
    seen: int | None = None
    with server.client() as client:
        try:
            seen = client.post(path, content=chunks(body) if chunked else body, headers=headers).status_code
        except httpx.TransportError:
            pass  # the server answered and closed before taking the rest: its log says what it answered
    line = access_line(server, request_id)
    return seen, line, (status_kib(pid, "VmHWM") - before) / 1024


@pytest.mark.parametrize("chunked", [False, True], ids=["content-length", "chunked"])
@pytest.mark.parametrize(
    "path, body",
    [
        ("/v1/render/sheet", zeros_sheet(4 * 1024 * 1024)),
        ("/v1/render", lights_scene(8 * 1024 * 1024)),
        ("/v1/render/sheet", empty_variations(8 * 1024 * 1024)),
    ],
    ids=["sheet-4MiB-values", "render-8MiB-lights", "sheet-8MiB-variations"],
)
def test_an_oversized_json_body_is_refused_before_it_is_read(server, path, body, chunked):
    received_before = body_bytes(server)
    seen, line, rss_mib = measured_post(server, path, body, chunked)
    received = body_bytes(server) - received_before
    print(f"\n{len(body)} bytes offered: {line['status']} in {line['ms']} ms (server), "
          f"app received {received:.0f} bytes, API peak RSS +{rss_mib:.1f} MiB")
    assert line["status"] == 413 and seen in (None, 413)
    assert line["ms"] < TIME_LIMIT_MS
    assert rss_mib < RSS_LIMIT_MIB
    assert received <= (MAX_JSON_BYTES + STREAM_SLACK if chunked else 0)  # a declared length: none read


def test_the_413_is_the_json_error_model(server):
    with server.client() as client:
        r = client.post("/v1/render/sheet", content=zeros_sheet(MAX_JSON_BYTES + 1),
                        headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert r.json()["field"] == "body" and f"limit of {MAX_JSON_BYTES} bytes" in r.json()["message"]


def test_a_body_under_the_bound_costs_memory_in_proportion_to_it(server):
    # Not a bound the fix adds but what it leaves: pydantic parses a whole JSON document before a
    # max_length is checked (~70 bytes of the API process per value of a list of zeros), so a body
    # under the bound costs memory in proportion to its size, which the bound caps. Calibrated in
    # the same run: a quarter of the body first, then the whole; the whole may cost 4 times the
    # quarter with a margin of 1.5 and 2 MiB of noise (measured: +4 to +5, then +12 to +18 MiB).
    quarter, whole = zeros_sheet(MAX_JSON_BYTES // 4), zeros_sheet(MAX_JSON_BYTES - 1024)
    answers = [measured_post(server, "/v1/render/sheet", body, chunked=False) for body in (quarter, whole)]
    (seen_q, _, rss_q), (seen, line, rss) = answers
    print(f"\n{len(quarter)} bytes: +{rss_q:.1f} MiB; "
          f"{len(whole)} bytes: {seen} in {line['ms']} ms, +{rss:.1f} MiB")
    assert seen_q == seen == line["status"] == 422
    assert rss < 4 * 1.5 * rss_q + 2.0


@pytest.mark.parametrize("tiles", [37, 256, 257])
def test_sheet_tiles_are_counted_before_they_are_expanded(server, tiles):
    with server.client() as client:
        r = client.post("/v1/render/sheet", json={"mesh": "cube", "vary": {"field": "material.m",
                                                                           "values": [1.0] * tiles}})
        v = client.post("/v1/render/sheet", json={"mesh": "cube", "variations": [{}] * tiles})
    for answer, field in ((r, "vary.values"), (v, "variations")):
        assert answer.status_code == 422 and answer.json()["field"] == field, answer.text
        words = f"{tiles} tiles" if tiles <= 256 else "at most 256 items"
        assert words in answer.json()["message"]


def test_a_multipart_scene_part_gets_the_json_bound(server):
    light = '{"type":"directional"}'
    scene = '{"lights":[' + ",".join([light] * (MAX_JSON_BYTES // len(light))) + "]}"
    files = {"mesh": ("quad.obj", OBJ), "parts.mtl": ("parts.mtl", MTL)}
    with server.client() as client:
        as_field = client.post("/v1/render", files=files, data={"scene": scene})
        as_file = client.post("/v1/render", files={**files, "scene": ("scene.json", scene.encode())})
        sheet = client.post("/v1/render/sheet", files=files, data={"sheet": scene})
    for answer, field in ((as_field, "scene"), (as_file, "scene"), (sheet, "sheet")):
        assert answer.status_code == 413, answer.text
        assert answer.json()["field"] == field and "FACET_MAX_JSON_BYTES" in answer.json()["message"]


@pytest.mark.parametrize("key", ["scene", "ks", "camera.eye"])
@pytest.mark.parametrize(
    "text",
    ["[" * 3000, '{"a":' * 600, "[" * (MAX_JSON_DEPTH + 1) + "]" * (MAX_JSON_DEPTH + 1)],
    ids=["3000-arrays", "600-objects", "bound+1"],
)
def test_deep_query_json_is_a_422(server, key, text):
    with server.client() as client:
        r = client.get("/v1/render/cube", params={key: text})
    assert r.status_code == 422, r.text[:300]
    assert r.headers["content-type"].startswith("application/json")
    assert r.json()["field"] == key and "nested more than" in r.json()["message"]


def test_query_json_over_the_size_bound_is_a_422(server):
    with server.client() as client:
        r = client.get("/v1/render/cube", params={"scene": '{"a":' + "1" * MAX_QUERY_JSON_BYTES + "}"})
        nested_ok = client.get("/v1/render/cube", params={"scene": json.dumps(SMALL), "ks": "0.5"})
    assert r.status_code == 422 and r.json()["field"] == "scene" and "limit" in r.json()["message"]
    assert nested_ok.status_code == 200


def test_a_material_name_outside_latin_1_renders_every_time(server):
    files = {"mesh": ("quad.obj", OBJ), "parts.mtl": ("parts.mtl", MTL)}
    with server.client() as client:
        scene = {"scene": json.dumps(SMALL)}
        answers = [client.post("/v1/render", files=files, data=scene) for _ in range(2)]
    for r in answers:
        assert r.status_code == 200, r.text
        header = r.headers["x-mesh-notes"]
        assert header.isascii() and "%E2%82%ACvil" in header
        assert "material '€vil', which no material file defines" in unquote(header)


def test_a_control_character_in_a_material_name_is_refused_with_a_note(server):
    obj = OBJ.replace(b"\xe2\x82\xacvil", b"red\rmap_Kd tex.png")
    files = {"mesh": ("quad.obj", obj), "parts.mtl": ("parts.mtl", MTL)}
    with server.client() as client:
        r = client.post("/v1/render", files=files, data={"scene": json.dumps(SMALL)})
        metrics = client.get("/metrics").text
    assert r.status_code == 200, r.text
    note = unquote(r.headers["x-mesh-notes"])
    assert "material name 'red\\rmap_Kd tex.png' contains control characters: not read" in note
    assert "facet_sandbox_blocked_total{" not in metrics


@pytest.mark.parametrize("text", ["plain; notes", "€vil", "a\r\nb", "100% \u2028 \0", "ü" * 600])
def test_header_text_is_printable_ascii_that_unquotes_to_the_text(text):
    header = header_text(text, MAX_NOTES_HEADER)
    assert header.isascii() and header.isprintable() and len(header) <= MAX_NOTES_HEADER
    assert text.startswith(unquote(header))  # cut only between characters, never inside a %XX
    assert unquote(header) == text or len(header) > MAX_NOTES_HEADER - 6  # whole unless cut at the limit


def test_json_depth_counts_brackets_outside_strings():
    assert json_depth('{"a": [1, {"b": "[[[{"}], "c": "\\\\"}') == 3
    assert json_depth("[" * 5000) == 5000 and json_depth('"[[["') == 0 and json_depth("1") == 0
