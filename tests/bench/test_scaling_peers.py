"""``facet bench scaling --peers``: the tori, the table's shape and the rows of a quick run
(never their timings)."""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from app.bench.peers import load_runner
from app.cli.main import main

runner = load_runner()
import scaling_rows  # noqa: E402  (bench/peers, on sys.path once the runner is loaded)

FACET_LIMIT = 5_000_000  # Facet's default max_triangles: the biggest point must be drawable


def test_tori_are_closed_meshes_of_the_asked_size() -> None:
    for asked in (10_000, 40_000):
        v, f = scaling_rows.torus(asked)
        assert len(f) == 4 * scaling_rows.tube_segments(asked) ** 2
        assert abs(len(f) / asked - 1.0) <= 0.01
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        _, uses = np.unique(edges, axis=0, return_counts=True)
        assert set(uses.tolist()) == {2}  # closed and manifold: every edge between two faces
        r = np.hypot(v[:, 0], v[:, 2]) - scaling_rows.MAJOR
        assert np.allclose(np.hypot(r, v[:, 1]), scaling_rows.MINOR, atol=1e-12)
    counts = [4 * scaling_rows.tube_segments(n) ** 2 for n in scaling_rows.POINTS]
    assert counts == sorted(counts) and counts[0] >= 10_000 - 100
    assert 4_800_000 <= counts[-1] <= FACET_LIMIT  # the 5 M row, under the limit


def test_table_has_a_row_per_count_and_ratios_per_peer() -> None:
    rows = [{"runner": "facet", "triangles": 10_000, "wall_s": 1.0, "cpu_s": 0.8, "rss_mb": 100.0},
            {"runner": "vtk", "triangles": 10_000, "wall_s": 2.0, "cpu_s": 1.6, "rss_mb": 400.0},
            {"runner": "facet", "triangles": 99_856, "wall_s": 3.0, "cpu_s": 2.5, "rss_mb": 300.0}]
    lines = scaling_rows.table(rows).splitlines()
    assert lines[0].split() == ["triangles", "facet", "s", "/", "CPU", "/", "MB", "vtk", "s", "/", "CPU", "/",
                                "MB", "facet/vtk", "CPU,", "MB"]
    assert len(lines) == 2 + 2
    assert lines[2].split() == ["10,000", "1.00", "/", "0.80", "/", "100", "2.00", "/", "1.60", "/", "400",
                                "0.50,", "0.25"]
    assert lines[3].split() == ["99,856", "3.00", "/", "2.50", "/", "300", "-", "-"]


def test_measure_keeps_the_runs_and_notes_a_failing_runner(tmp_path: Path) -> None:
    def run_process(cmd: list[str], timeout: float, env: dict) -> SimpleNamespace:
        out = Path(cmd[-1])
        if "bad" not in cmd[0]:
            out.write_bytes(b"png")
        return SimpleNamespace(rc=0 if "bad" not in cmd[0] else 1, wall_s=0.5, cpu_s=0.4, rss_mb=99.0,
                               error=lambda: "it broke")

    class Fake:
        env: dict = {}

        def __init__(self, name: str):
            self.name = name

        def thumb_cmd(self, mesh: str, size: int, out: str) -> list[str]:
            return [self.name, mesh, str(size), out]

    tori = {10_000: str(tmp_path / "t.stl")}
    rows, notes = scaling_rows.measure({"facet": Fake("facet"), "bad": Fake("bad")}, tori, 64, 3, 10.0,
                                       run_process, lambda _: None)
    assert rows == [{"runner": "facet", "triangles": 10_000, "size": 64, "repeat": 3, "wall_s": 0.5,
                     "cpu_s": 0.4, "rss_mb": 99.0}]
    assert notes == ["bad 10,000: it broke"]


def test_quick_run_has_a_row_per_runner_and_point(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "stdout", io.StringIO())
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    status = main(["bench", "scaling", "--quick", "--peers", "facet,floor,vtk", "--size", "64",
                   "--out", str(tmp_path), "--bench-python", str(tmp_path / "no-venv" / "python")])
    assert status == 0
    document = json.loads((tmp_path / "scaling-peers.json").read_text())
    assert document["settings"]["skipped"] == ["vtk"]
    got = [(r["runner"], r["triangles"]) for r in document["rows"]]
    assert got == [(n, t) for t in (10_000, 40_000) for n in ("facet", "floor")]
    assert all(r["wall_s"] > 0 and r["rss_mb"] > 0 for r in document["rows"])
    assert document["notes"] == []
    assert (tmp_path / "scaling-peers.txt").read_text().startswith("triangles")


def test_plot_writes_a_png(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    rows = [{"runner": n, "triangles": t, "wall_s": t / 1e4, "cpu_s": t / 2e4, "rss_mb": 100 + t / 1e3}
            for n in ("facet", "floor") for t in (10_000, 100_000)]
    scaling_rows.plot(rows, tmp_path / "p.png", "test")
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
