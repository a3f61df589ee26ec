"""The manifest commits records in groups: the output folder is made durable (syncfs) before the
group's lines are written, a group closes at its size, after its age (background flusher) or on
close, and nothing appended is ever lost on a clean close."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from app.batch import manifest
from app.batch.manifest import ManifestWriter, Record, read_records
from app.common import files


def record(name: str) -> Record:
    return Record(source="/s", source_sha256="a", scene="b", view="iso", output=name, status="ok")


@pytest.fixture
def events(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """What happened, in order: "sync" for each syncfs, "write:N" for each write of N lines."""
    seen: list[str] = []
    monkeypatch.setattr(manifest, "sync_filesystem", lambda folder: seen.append(f"sync:{Path(folder).name}"))
    real = ManifestWriter._write

    def write(self: ManifestWriter, data: bytes) -> None:
        lines = data.count(b"\n")
        seen.append(f"write:{lines}")
        real(self, data)

    monkeypatch.setattr(ManifestWriter, "_write", write)
    return seen


def test_a_full_group_syncs_the_outputs_then_writes_its_lines(tmp_path: Path, events: list[str]) -> None:
    path = tmp_path / "m.jsonl"
    with ManifestWriter(path, outputs=tmp_path / "out", group_s=60.0, group_records=3) as writer:
        for i in range(7):
            writer.append(record(f"{i}.png"))
        assert events == ["sync:out", "write:3", "sync:out", "write:3"]
        assert len(read_records(path)) == 6  # the seventh waits for its group
    assert events[-2:] == ["sync:out", "write:1"]
    assert list(read_records(path)) == [f"{i}.png" for i in range(7)]


def test_a_stale_group_is_committed_without_another_append(tmp_path: Path, events: list[str]) -> None:
    path = tmp_path / "m.jsonl"
    with ManifestWriter(path, outputs=tmp_path, group_s=0.05, group_records=100) as writer:
        writer.append(record("a.png"))
        deadline = time.monotonic() + 10.0
        while not read_records(path) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert list(read_records(path)) == ["a.png"]
        assert events[:2] == [f"sync:{tmp_path.name}", "write:1"]


def test_commit_and_no_outputs(tmp_path: Path, events: list[str]) -> None:
    path = tmp_path / "m.jsonl"
    with ManifestWriter(path, group_s=60.0) as writer:
        writer.append(record("a.png"))
        writer.commit()
        assert events == ["write:1"] and list(read_records(path)) == ["a.png"]
        writer.commit()  # nothing pending: nothing written
        assert events == ["write:1"]


def test_sync_filesystem_and_a_write_that_is_not_yet_durable(tmp_path: Path) -> None:
    target = files.write_atomic(tmp_path / "a.png", b"png", durable=False)
    assert target.read_bytes() == b"png" and [p.name for p in tmp_path.iterdir()] == ["a.png"]
    files.sync_filesystem(tmp_path)  # syncfs on Linux; must not raise
    with pytest.raises(FileNotFoundError):
        files.sync_filesystem(tmp_path / "missing")
