"""``facet bench peers --quick``: the format of its output (never its timings)."""

from __future__ import annotations

import io
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from app.bench.peers import load_runner
from app.cli.main import main

runner = load_runner()


@pytest.fixture(scope="module")
def quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, str, str]:
    """A quick run as on a clean clone: no bench venv, so no Python peer can be installed."""
    out = tmp_path_factory.mktemp("peers")
    capture = pytest.MonkeyPatch()
    stdout, stderr = io.StringIO(), io.StringIO()
    capture.setattr(sys, "stdout", stdout)
    capture.setattr(sys, "stderr", stderr)
    try:
        status = main(["bench", "peers", "--quick", "--out", str(out),
                       "--peers", "facet,floor,floor-validate,pyrender,vtk,f3d",
                       "--bench-python", str(out / "no-venv" / "bin" / "python")])
    finally:
        capture.undo()
    assert status == 0
    return json.loads((out / "peers.json").read_text()), stdout.getvalue(), stderr.getvalue()


def test_only_facet_and_floor_rows_when_no_peer_is_installed(quick: tuple[dict, str, str]) -> None:
    document, stdout, stderr = quick
    assert document["runners"] == ["facet", "floor", "floor-validate"]
    assert document["skipped"] == ["pyrender", "vtk", "f3d"]
    for name in ("pyrender", "vtk", "f3d"):
        assert f"skipped {name}: no bench venv" in stderr
        assert f"skipped: {name}" in stdout
    assert {r["runner"] for r in document["rows"]} == {"facet", "floor", "floor-validate"}


def test_every_metric_for_both_runners(quick: tuple[dict, str, str]) -> None:
    document, _, _ = quick
    plan = runner.Plan.quick()
    metrics = {"warm_ms", "warm_cpu_ms", "cold_ms", "cold_cpu_ms", "cold_rss_mb",
               *[f"batch_j{j}_per_s" for j in plan.batch_jobs]}
    for name in ("facet", "floor", "floor-validate"):
        got = {r["metric"] for r in document["rows"] if r["runner"] == name}
        assert got == metrics, name
    for row in document["rows"]:
        assert row["size"] in plan.sizes
        assert isinstance(row["value"], float) and math.isfinite(row["value"]) and row["value"] > 0
    assert document["notes"] == []
    assert document["meshes"] == {"ico300": 320}
    assert document["batch_files"] == plan.batch_files


def test_table_has_a_ratio_column_per_peer(quick: tuple[dict, str, str]) -> None:
    document, stdout, _ = quick
    lines = document["table"].splitlines()
    assert lines[0].split() == ["metric", "mesh", "size", "facet", "floor", "floor-validate", "facet/floor",
                                "facet/floor-validate"]
    assert len(lines) == 2 + 6 + 1  # header, rule, 6 rows, the legend
    assert document["table"] in stdout
    by_key = {(r["metric"], r["runner"]): r["value"] for r in document["rows"]}
    cold = next(line for line in lines if line.startswith("cold thumb ms"))
    ratio, ratio_validating = float(cold.split()[-2]), float(cold.split()[-1])
    assert ratio == pytest.approx(by_key[("cold_ms", "facet")] / by_key[("cold_ms", "floor")], abs=0.006)
    assert ratio_validating == pytest.approx(
        by_key[("cold_ms", "facet")] / by_key[("cold_ms", "floor-validate")], abs=0.006)
    assert Path(document["plan"]["meshes"][0]).name == "ico300"


def test_acceptance_is_against_the_validating_floor(quick: tuple[dict, str, str]) -> None:
    document, stdout, _ = quick
    by_key = {(r["metric"], r["runner"]): r["value"] for r in document["rows"]}
    entries = {e["metric"]: e for e in document["acceptance"]}
    assert set(entries) == {"cold_ms", "cold_rss_mb", "batch_j1_per_s"}  # warm targets: 256² only
    for metric, entry in entries.items():
        assert entry["ratio"] == pytest.approx(by_key[(metric, "facet")] / by_key[(metric, "floor-validate")])
        assert entry["holds"] == (entry["ratio"] <= entry["bound"] if entry["sense"] == "max"
                                  else entry["ratio"] >= entry["bound"])
    assert document["acceptance_text"] in stdout
    assert document["acceptance_text"].startswith("acceptance (facet/floor-validate, small meshes):")


def test_acceptance_bounds_and_big_rows() -> None:
    acceptance = sys.modules["acceptance"]
    rows = [{"metric": "cold_ms", "runner": "facet", "mesh": m, "size": 256, "value": 115.0} for m in "sb"]
    rows += [{"metric": "cold_ms", "runner": "floor-validate", "mesh": m, "size": 256, "value": 100.0}
             for m in "sb"]
    rows += [{"metric": "batch_j1_per_s", "runner": r, "mesh": "mixed", "size": 256, "value": v}
             for r, v in (("facet", 8.0), ("floor-validate", 10.0))]
    rows += [{"metric": "warm_ms", "runner": r, "mesh": "s", "size": size, "value": v}
             for size in (256, 1024) for r, v in (("facet", 1.3), ("floor-validate", 1.0))]
    doc = {"rows": rows, "meshes": {"s": 1000, "b": 1_310_720}}
    got = {(e["metric"], e["mesh"], e["size"]): e["holds"] for e in acceptance.ratios(doc)}
    assert got == {("cold_ms", "s", 256): True, ("batch_j1_per_s", "mixed", 256): False,
                   ("warm_ms", "s", 256): False}  # 1.15 ok, 0.8 < 0.9, 1.3 > 1.2; no 1024² warm, no big row
    assert "1 of 3 hold" in acceptance.report(acceptance.ratios(doc))


def test_stages_compare_the_floor_with_facet(quick: tuple[dict, str, str]) -> None:
    stages = quick[0]["stages"]
    assert list(stages) == ["facet"]
    floor, facet = stages["facet"]["floor"]["stages"], stages["facet"]["facet"]["stages"]
    assert [(r["mesh"], r["size"]) for r in floor] == [("ico300", 64)]
    assert [(r["mesh"], r["size"]) for r in facet] == [("ico300", 64)]
    for name in ("parse", "prepare", "upload", "draw", "readback", "encode"):
        assert floor[0][f"{name}_ms"] >= 0.0
    for name in ("parse", "upload", "draw", "readback", "encode", "total"):
        assert facet[0][f"{name}_ms"] >= 0.0


def test_table_with_peers_and_gaps() -> None:
    rows = [
        {"metric": "warm_ms", "runner": "facet", "mesh": "m", "size": 256, "value": 2.0},
        {"metric": "warm_ms", "runner": "vtk", "mesh": "m", "size": 256, "value": 4.0},
        {"metric": "batch_j1_per_s", "runner": "facet", "mesh": "mixed", "size": 256, "value": 60.0},
        {"metric": "batch_j1_per_s", "runner": "stl-thumb", "mesh": "mixed", "size": 256, "value": 20.0},
    ]
    lines = runner.table({"rows": rows}).splitlines()
    assert lines[0].split() == ["metric", "mesh", "size", "facet", "vtk", "stl-thumb", "facet/vtk",
                                "facet/stl-thumb"]
    assert lines[2].split()[-5:] == ["2.00", "4.00", "-", "0.50", "-"]
    assert lines[3].split()[-5:] == ["60.0", "-", "20.0", "-", "3.00"]


def test_a_missing_stl_thumb_is_skipped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setattr(runner, "REPO", tmp_path)
    said: list[str] = []
    assert runner.find_runners(["stl-thumb", "nope"], str(tmp_path / "python"), said.append) == {}
    assert said[0].startswith("skipped stl-thumb: not installed (cargo install stl-thumb")
    assert said[1].startswith("skipped nope: unknown peer")


def test_big_mesh_rows_are_noisy_icospheres() -> None:
    """Issue 21's rows: the scan-like and pathological meshes are the icosphere of their level with
    each vertex moved along its normal (the radius) by Gaussian noise of NOISE[name] mean edge
    lengths: no move across the normal (1e-12), the moves' spread within 10 % of the stated sigma
    (2,562 vertices at level 4), the same mesh in every run (a fixed seed)."""
    common = sys.modules["_common"]
    assert set(runner.BIG_MESHES) <= set(runner.MESHES) and set(runner.NOISE) <= set(runner.MESHES)
    assert {runner.MESHES[name] for name in runner.BIG_MESHES} == {("ico", 8)}
    v, f = common.icosphere(4)
    edge = float(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean())
    for sigma in sorted(set(runner.NOISE.values())):
        moved = common.displace(v, f, sigma, seed=21)
        along = np.einsum("ij,ij->i", moved, v)  # signed radius: v is the unit normal
        assert np.abs(moved - along[:, None] * v).max() <= 1e-12
        assert abs(float(np.std(along - 1.0)) / (sigma * edge) - 1.0) <= 0.1
        assert np.array_equal(moved, common.displace(v, f, sigma, seed=21))
