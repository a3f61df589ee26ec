"""``facet thumbs --from-list FILE``: inputs named one a line, relative to the list's folder;
a missing one is its own read_failed record (the planner never opens or stats them); bad lists
are usage errors (exit 2, nothing rendered)."""

from __future__ import annotations

from pathlib import Path

import pytest
import trimesh

from app.batch.listing import listed_sources
from app.batch.manifest import read_records
from app.batch.plan import BatchError
from app.cli.main import main


def test_a_list_renders_its_lines_and_records_the_missing(tmp_path: Path) -> None:
    data = trimesh.creation.icosphere(subdivisions=1).export(file_type="stl")
    (tmp_path / "in" / "cars").mkdir(parents=True)
    (tmp_path / "in" / "cars" / "a.stl").write_bytes(data)
    (tmp_path / "in" / "b.stl").write_bytes(data)
    listing = tmp_path / "in" / "list.txt"
    listing.write_text("# two meshes and a missing one\ncars/a.stl\n\nb.stl\ncars/a.stl\nnot/here.stl\n")
    out = tmp_path / "out"
    assert main(["thumbs", "--from-list", str(listing), "-o", str(out), "--size", "32", "--no-progress"]) == 1
    records = read_records(out / "manifest.jsonl")
    assert {rel: r.status for rel, r in records.items()} == {
        "cars/a.png": "ok", "b.png": "ok", "not/here.png": "read_failed"}
    assert "no such file" in (records["not/here.png"].reason or "")
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*.png")) == ["b.png", "cars/a.png"]


def test_bad_lists_are_usage_errors(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["thumbs", "-o", str(out), "--no-progress"]) == 2  # neither SRC nor a list
    (tmp_path / "up.txt").write_text("ok.stl\n../etc/passwd\n")
    with pytest.raises(BatchError, match="line 2"):
        listed_sources(tmp_path / "up.txt")
    assert main(["thumbs", "--from-list", str(tmp_path / "up.txt"), "-o", str(out), "--no-progress"]) == 2
    assert main(["thumbs", "--from-list", str(tmp_path / "none.txt"), "-o", str(out), "--no-progress"]) == 2
    assert not out.exists() or not list(out.rglob("*.png"))
    sources = listed_sources(_write(tmp_path / "abs.txt", "/data/m/a.stl\n"))
    assert [(str(s.path), str(s.rel)) for s in sources] == [("/data/m/a.stl", "data/m/a.stl")]


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path
