"""The batch on hostile trees (issue 19 item 5): a source that is a link to ``/dev/zero`` or
``/etc/passwd``, a FIFO, a link out of the folder walked are each a failed manifest record within
a second, never a hang or a crash; a link inside OUTDIR (to a folder or a file outside) gets no
output and nothing is written outside; a link that stays inside the folder walked is followed.

Time bounds: a refusal is an ``open`` and an ``fstat`` (microseconds); each refused file's
recorded read time is bounded by 1 s (a margin of over 1000x on a loaded 2-core machine), and a
run with them by the same run's calibration (the good files alone) plus 10 s. Without the fix, the
FIFO blocks until the per-file timeout and ``/dev/zero`` reads until MemoryError."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path, PurePosixPath

import pytest
import trimesh

from app.batch.manifest import ManifestError, read_records
from app.batch.plan import Source, source_digest
from app.batch.runner import thumbnails
from app.cli.main import main
from app.common.files import DEFAULT_MODE, UnsafeOutput, write_atomic_under

SIZE = 32
# A refusal reads nothing: measured 0.13-0.27 ms per refused source at load 13-15 on a 2-core EPYC
# VM, so 1 s is over 3,000x that; what the fix prevents is unbounded (a FIFO blocks until the 30 s
# file timeout, /dev/zero reads until MemoryError at 2 GB, i.e. seconds).
READ_BOUND_S = 1.0
# The whole hostile run against the same run of the good files alone (the baseline, measured in the
# same test): refusals add under a second in all; 10 s covers a worker restart and load spikes and is
# still a third of the 30 s a blocked FIFO alone would add.
RUN_MARGIN_S = 10.0
FILE_TIMEOUT_S = 30.0  # the per-file timeout: what a FIFO would cost without the fix


def stl() -> bytes:
    return trimesh.creation.icosphere(subdivisions=1).export(file_type="stl")


def run(src: list[Path], out: Path) -> tuple[dict, float]:
    start = time.perf_counter()
    summary = thumbnails(src, out, size=SIZE, jobs=1, progress=False, timeout=FILE_TIMEOUT_S)
    elapsed = time.perf_counter() - start
    records = {r.output: r for r in read_records(out / "manifest.jsonl").values()}
    assert summary.succeeded + summary.failed == len(records)
    return records, elapsed


def hostile_tree(root: Path) -> Path:
    src = root / "models"
    (src / ".store").mkdir(parents=True)
    (src / "good.stl").write_bytes(stl())
    (src / ".store" / "kept.stl").write_bytes(stl())  # hidden: found only through the link below
    (src / "inside.stl").symlink_to(src / ".store" / "kept.stl")
    (src / "zero.stl").symlink_to("/dev/zero")
    (src / "passwd.obj").symlink_to("/etc/passwd")
    os.mkfifo(src / "fifo.stl")
    elsewhere = root / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "real.stl").write_bytes(stl())
    (src / "outside.stl").symlink_to(elsewhere / "real.stl")  # a good mesh, but out of the folder
    return src


def test_hostile_sources_fail_fast_and_links_inside_are_followed(tmp_path: Path) -> None:
    calibration = tmp_path / "calibration"
    calibration.mkdir()
    (calibration / "good.stl").write_bytes(stl())
    _, baseline_s = run([calibration], tmp_path / "thumbs-calibration")

    records, elapsed = run([hostile_tree(tmp_path)], tmp_path / "thumbs")
    status = {rel: r.status for rel, r in records.items()}
    assert status == {"good.png": "ok", "inside.png": "ok", "zero.png": "failed", "passwd.png": "failed",
                      "fifo.png": "failed", "outside.png": "failed"}
    expected = {"zero.png": "leaves the folder walked", "passwd.png": "leaves the folder walked",
                "outside.png": "leaves the folder walked", "fifo.png": "not a regular file"}
    for rel, words in expected.items():
        reason = records[rel].reason or ""
        assert words in reason and "status 422" in reason, (rel, reason)
        assert records[rel].timings["read"] <= READ_BOUND_S, (rel, records[rel].timings)
    assert elapsed <= baseline_s + RUN_MARGIN_S, (elapsed, baseline_s)


def test_a_device_named_directly_is_refused(tmp_path: Path) -> None:
    """A link named on the command line is followed (the user chose it), but what it reaches must
    still be a regular file."""
    (tmp_path / "zero.stl").symlink_to("/dev/zero")
    records, _ = run([tmp_path / "zero.stl"], tmp_path / "thumbs")
    assert records["zero.png"].status == "failed"
    assert "not a regular file" in (records["zero.png"].reason or "")
    assert records["zero.png"].timings["read"] <= READ_BOUND_S


def test_links_inside_outdir_get_no_output(tmp_path: Path) -> None:
    src, out, outside = tmp_path / "models", tmp_path / "thumbs", tmp_path / "outside"
    (src / "cars").mkdir(parents=True)
    for rel in ("cars/a.stl", "b.stl", "c.stl"):
        (src / rel).write_bytes(stl())
    outside.mkdir()
    (outside / "victim.png").write_bytes(b"keep me")
    out.mkdir()
    (out / "cars").symlink_to(outside, target_is_directory=True)  # a folder link
    (out / "b.png").symlink_to(outside / "victim.png")  # a file link
    records, _ = run([src], out)
    assert records["c.png"].status == "ok" and (out / "c.png").stat().st_size == records["c.png"].png_bytes
    for rel in ("cars/a.png", "b.png"):
        assert records[rel].status == "failed", rel
        assert "no output written" in (records[rel].reason or "") and "symbolic link" in records[rel].reason
    assert sorted(p.name for p in outside.iterdir()) == ["victim.png"]  # nothing new, no temp file
    assert (outside / "victim.png").read_bytes() == b"keep me"
    assert (out / "b.png").is_symlink() and (out / "cars").is_symlink()
    assert not [p for p in out.rglob("*.tmp")]


def test_a_manifest_that_is_a_link_is_refused_before_anything_runs(tmp_path: Path) -> None:
    src, out, elsewhere = tmp_path / "models", tmp_path / "thumbs", tmp_path / "elsewhere.jsonl"
    src.mkdir()
    (src / "a.stl").write_bytes(stl())
    out.mkdir()
    elsewhere.write_bytes(b"")
    (out / "manifest.jsonl").symlink_to(elsewhere)
    with pytest.raises(ManifestError, match="symbolic link"):
        thumbnails([src], out, size=SIZE, progress=False)
    assert main(["thumbs", str(src), "-o", str(out), "--size", str(SIZE), "--no-progress"]) == 2  # usage
    assert elsewhere.read_bytes() == b"" and not (out / "a.png").exists()


def test_the_resume_digest_of_a_fifo_does_not_block(tmp_path: Path) -> None:
    """The parent hashes sources that have a record (resume); a source swapped for a FIFO gives
    the unreadable digest "" at once instead of blocking the whole batch."""
    fifo = tmp_path / "m.stl"
    os.mkfifo(fifo)
    found: list[str] = []
    source = Source(fifo, PurePosixPath("m.stl"), tmp_path)
    worker = threading.Thread(target=lambda: found.append(source_digest(source)), daemon=True)
    worker.start()
    worker.join(timeout=5.0)
    if worker.is_alive():  # unblock the open before failing
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        worker.join(timeout=5.0)
    assert found == [""]


def test_write_atomic_under_creates_folders_and_never_steps_through_a_link(tmp_path: Path) -> None:
    root, outside = tmp_path / "out", tmp_path / "outside"
    (root / "a").mkdir(parents=True)
    outside.mkdir()
    write_atomic_under(root, "a/b/c.png", b"png")  # missing folders are made, inside the root
    assert (root / "a" / "b" / "c.png").read_bytes() == b"png"
    assert (root / "a" / "b" / "c.png").stat().st_mode & 0o777 == DEFAULT_MODE
    (root / "a" / "deep").symlink_to(outside, target_is_directory=True)  # a link two steps down
    for rel in ("a/deep/x.png", "a/deep/new/x.png", "../outside/x.png", "a/../x.png"):
        with pytest.raises(UnsafeOutput):
            write_atomic_under(root, rel, b"png")
    assert list(outside.iterdir()) == [] and not (tmp_path / "x.png").exists()
    assert sorted(p.name for p in (root / "a" / "b").iterdir()) == ["c.png"]  # no temp file left
