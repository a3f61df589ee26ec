"""``facet bench accuracy|variants|scaling --quick``: output format (table header, JSON keys, CSV),
and the shared helpers of app/bench/_common.py. Benchmarks measure; nothing here asserts on time."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from app.bench import _common
from app.cli.main import main

MACHINE_KEYS = {"cpu", "cores", "gl_backend", "gl_renderer", "gl_version", "max_samples"}


def header(text: str, first: str) -> list[str]:
    """The column names of the table whose header line starts with ``first``."""
    for line in text.splitlines():
        if line.strip().startswith(first + "  "):
            return re.split(r"\s{2,}", line.strip())
    raise AssertionError(f"no table starting with {first!r} in:\n{text}")


def run_bench(kind: str, out: Path, capsys, *extra: str) -> tuple[str, dict]:
    assert main(["bench", kind, "--quick", "--out", str(out), *extra]) == 0
    text = capsys.readouterr().out
    document = json.loads((out / f"{kind}.json").read_text())
    assert document["bench"] == kind
    assert MACHINE_KEYS <= set(document["machine"])
    assert document["settings"]["quick"] is True
    with open(out / f"{kind}.csv", newline="") as handle:
        table = list(csv.DictReader(handle))
    assert len(table) == len(document["rows"]) > 0
    assert text.startswith("machine: ")
    return text, document


def test_accuracy_quick(tmp_path: Path, capsys) -> None:
    text, doc = run_bench("accuracy", tmp_path, capsys)
    columns = "mesh tris mode size msaa used ms gl_ms rmse max peak shift cov% edge".split()
    assert header(text, "mesh") == [c.replace("_", " ") for c in columns]
    row_keys = set("mesh triangles mode size msaa samples ms gl_ms frames rmse max".split())
    row_keys |= {"peak_err", "peak_shift", "cov_rmse", "cov_bias", "edge_rmse"}
    assert all(row_keys <= set(row) for row in doc["rows"])
    assert {r["mode"] for r in doc["rows"]} == {"flat", "gouraud", "phong"}
    assert {r["mesh"] for r in doc["rows"]} >= {"icosphere0", "icosphere4", "teapot"}
    assert all(r["samples"] <= r["msaa"] for r in doc["rows"])
    assert "fastest sphere configuration within an RMSE budget" in text
    assert {"best", "notes", "units"} <= set(doc)
    # more tessellation, less error: icosphere 4 beats icosphere 0 in Phong shading
    phong = {r["mesh"]: r["rmse"] for r in doc["rows"] if r["mode"] == "phong" and r["msaa"] == 1}
    assert phong["icosphere4"] < phong["icosphere0"]
    if importlib.util.find_spec("matplotlib") is not None:
        assert (tmp_path / "accuracy_pareto.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert "matplotlib is not installed" in text
    # the precision axis: each framebuffer against the analytic sphere, timed side by side
    precision = json.loads((tmp_path / "accuracy-precision.json").read_text())["rows"]
    clamp = [r for r in precision if r["tone"] == "clamp"]
    assert {r["precision"] for r in clamp} == {"unorm8", "float16", "float32"}
    assert {r["msaa"] for r in clamp} == {1, 4}
    for msaa in (1, 4):
        rmse = {r["precision"]: r["rmse"] for r in clamp if r["msaa"] == msaa}
        assert abs(rmse["unorm8"] - rmse["float32"]) <= 0.1  # the acceptance of issue 15
    heads = [re.split(r"\s{2,}", line.strip()) for line in text.splitlines() if line.startswith("size  msaa")]
    assert heads and heads[0][:4] == ["size", "msaa", "precision", "tone"]
    fit = [r for r in precision if r["tone"] == "fit"]
    assert fit and all(r["brightest"] < 255 for r in fit)  # fit never clips (and is darker than normalize)


def test_variants_quick(tmp_path: Path, capsys) -> None:
    text, doc = run_bench("variants", tmp_path, capsys)
    assert header(text, "scene")[:6] == [
        "scene",
        "mode",
        "specialised variant",
        "spec ms",
        "uber ms",
        "uber/spec",
    ]
    assert "program cache:" in text and "hit rate" in text
    mix = doc["light_mix"]  # 1-1024 lights: at most 8 compiled counts of a kind, then one storage variant
    assert mix["programs"] <= 9 and mix["hit_rate"] > 0.8 and max(mix["light_counts"]) == 1024
    scenes = [r["scene"] for r in doc["rows"]]
    assert scenes == ["1 dir, Ks=0", "1 point", "8 lights", "64 lights", "depth cue"]
    for row in doc["rows"]:
        assert {
            "ms_specialised",
            "ms_uber",
            "ratio",
            "compile_ms_specialised",
            "compile_ms_uber",
            "variant",
        } <= set(row)
        assert row["ratio"] == pytest.approx(row["ms_uber"] / row["ms_specialised"], rel=1e-6)
    assert "nospec" in doc["rows"][0]["variant"]  # Ks = 0: no specular code
    assert {"hits", "misses", "hit_rate", "compile_seconds"} <= set(doc["program_cache"])


def test_scaling_quick(tmp_path: Path, capsys) -> None:
    text, doc = run_bench("scaling", tmp_path, capsys)
    assert header(text, "variable") == ["variable", "x", "tris", "pixels", "lights", "ms", "p90", "frames"]
    for name in ("triangles", "pixels", "lights"):
        assert f"time ∝ {name}^" in text
    assert {f["variable"] for f in doc["fits"]} == {"triangles", "pixels", "lights"}
    assert all(math.isfinite(f["exponent"]) for f in doc["fits"])
    tris = [r["triangles"] for r in doc["rows"] if r["variable"] == "triangles"]
    assert tris == sorted(tris) and abs(tris[0] - 100) <= 10


# -- helpers --------------------------------------------------------------------------------


def test_fit_power_recovers_the_exponent() -> None:
    xs = [10.0, 100.0, 1000.0, 1e4]
    a, c = _common.fit_power(xs, [3.0 * x**0.75 for x in xs])
    assert a == pytest.approx(0.75, abs=1e-9) and c == pytest.approx(3.0, rel=1e-9)
    assert math.isnan(_common.fit_power([0.0, 1.0], [1.0, 2.0])[0])  # one positive pair: no fit


def test_time_frames_takes_the_median_after_warmup() -> None:
    calls = []
    timing = _common.time_frames(lambda: calls.append(1) or len(calls), frames=7, warmup=3)
    assert len(calls) == 10 and timing.frames == 7 and timing.result == 10
    assert timing.p10 <= timing.median <= timing.p90


def test_format_table_aligns_and_marks_missing() -> None:
    text = _common.format_table(
        [{"a": "x", "b": 1.5}, {"a": "long", "b": None}], [("a", "A", "s"), ("b", "B", ".1f")]
    )
    lines = text.splitlines()
    assert lines[0] == "   A    B" and lines[1] == "----  ---"
    assert lines[2] == "   x  1.5" and lines[3] == "long    -"


def test_interior_mask_and_errors() -> None:
    alpha = np.zeros((8, 8))
    alpha[1:7, 1:7] = 1.0
    inside = _common.interior_mask(alpha, np.ones((8, 8)))
    assert inside.sum() == 16 and inside[2:6, 2:6].all()
    rgb = np.full((8, 8, 3), 0.5)
    ref = rgb.copy()
    ref[3, 3] = 0.5 + 4 / 255
    rmse, worst = _common.shading_errors(rgb, ref, inside)
    assert worst == pytest.approx(4.0) and rmse == pytest.approx(4.0 / math.sqrt(16), rel=1e-9)
    depth = np.ones((8, 8))
    depth[:, 4:] = 2.0  # an occluding contour between columns 3 and 4
    assert not _common.interior_mask(alpha, np.ones((8, 8)), depth)[:, 2:6].any()


def test_peak_position_is_the_plateau_centroid() -> None:
    rgb = np.zeros((10, 10, 3))
    rgb[2:4, 6:8] = 0.9  # a flat-shaded highlight: a 2x2 plateau
    top, row, col = _common.peak(rgb, np.ones((10, 10), dtype=bool))
    assert top == pytest.approx(0.9 * 255) and (row, col) == (2.5, 6.5)
