"""Batch thumbnails: every format, failures recorded, resumable, crash- and kill-safe, and the
Ray engine giving the same pixels as the local one."""

from __future__ import annotations

import io
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from app.batch import local_engine as batch_local
from app.batch import stages as batch_worker
from app.batch.manifest import STATUSES, ManifestWriter, Record, read_records
from app.batch.plan import Source, discover, name_outputs, parse_views, view_scene
from app.batch.runner import BatchError, remove_stale_temps, thumbnails
from app.cli.main import main
from app.scene import Scene

REPO = Path(__file__).resolve().parents[2]
PNG_END = b"IEND\xaeB`\x82"
SIZE = 64


# ------------------------------------------------------------------------------------ helpers


def _write(path: Path, data: bytes | str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def make_good(folder: Path) -> list[Path]:
    """One small mesh in every supported format (STL both binary and ASCII)."""
    from trimesh.exchange.gltf import export_gltf

    ico = trimesh.creation.icosphere(subdivisions=1)
    box = trimesh.creation.box(extents=(1.0, 0.6, 0.4))
    cyl = trimesh.creation.cylinder(radius=0.5, height=1.2, sections=12)
    cone = trimesh.creation.cone(radius=0.6, height=1.0, sections=10)
    torus = trimesh.creation.torus(1.0, 0.35, major_sections=16, minor_sections=8)
    return [
        _write(folder / "stl" / "ico_binary.stl", ico.export(file_type="stl")),
        _write(folder / "stl" / "box_ascii.stl", box.export(file_type="stl_ascii")),
        _write(folder / "cylinder.obj", cyl.export(file_type="obj")),
        _write(folder / "cone.ply", cone.export(file_type="ply")),
        _write(folder / "nested" / "deep" / "box.off", box.export(file_type="off")),
        _write(folder / "nested" / "torus.glb", torus.export(file_type="glb")),
        _write(folder / "ico.gltf", export_gltf(trimesh.Scene(ico), embed_buffers=True)["model.gltf"]),
    ]


def make_bad(folder: Path) -> list[Path]:
    stl = trimesh.creation.icosphere(subdivisions=1).export(file_type="stl")
    rng = np.random.default_rng(7)
    return [
        _write(folder / "bad" / "truncated.stl", stl[: len(stl) // 2 + 13]),
        _write(folder / "bad" / "garbage.obj", bytes(rng.integers(0, 256, 3000, dtype=np.uint8))),
        _write(folder / "bad" / "empty.ply", b""),
    ]


def decode(path: Path) -> np.ndarray:
    """The PNG's pixels; fails on any truncated or corrupt file."""
    data = path.read_bytes()
    assert data.endswith(PNG_END), f"{path.name}: no IEND chunk at the end"
    with Image.open(path) as image:
        image.load()
        return np.asarray(image)


def manifest_lines(path: Path) -> list[dict]:
    """The complete lines (a killed run may leave a torn last one); each must be a JSON record."""
    complete = path.read_bytes().split(b"\n")[:-1]
    return [json.loads(line) for line in complete if line.strip()]


# ----------------------------------------------------------------------------------- planning


def test_views_labels_and_errors() -> None:
    assert parse_views("iso") == ["iso"]
    assert parse_views(["front,top", "side", "top"]) == ["front", "top", "side"]
    turns = parse_views("turntable:4")
    assert turns == ["turn000:4", "turn001:4", "turn002:4", "turn003:4"]
    azimuths = [view_scene(Scene(), v).camera.azimuth for v in turns]
    np.testing.assert_allclose(azimuths, [0.0, 90.0, 180.0, 270.0], atol=1e-12)
    assert view_scene(Scene(), "top").camera.elevation == 90.0
    for bad in ("diagonal", "turntable:0", "turntable:x", "iso,turntable:2,turntable:3", ""):
        with pytest.raises(BatchError):
            parse_views(bad)


def test_discovery_filters_and_names(tmp_path: Path) -> None:
    for rel in ("a.stl", "a.obj", "sub/b.ply", "sub/skip/c.off", ".hidden/d.stl", "notes.txt", "sub/.e.glb"):
        _write(tmp_path / "src" / rel, b"x")
    found = discover([tmp_path / "src"])
    assert [str(s.rel) for s in found] == ["a.obj", "a.stl", "sub/b.ply", "sub/skip/c.off"]
    assert [str(s.rel) for s in discover([tmp_path / "src"], include=["*.stl", "sub/*"])] == [
        "a.stl", "sub/b.ply", "sub/skip/c.off"]
    assert [str(s.rel) for s in discover([tmp_path / "src"], exclude=["skip", "a.*"])] == ["sub/b.ply"]
    names = name_outputs(found, ["iso"])
    assert [n["iso"] for n in names] == ["a.obj.png", "a.stl.png", "sub/b.png", "sub/skip/c.png"]
    names = name_outputs(found[2:3], ["iso", "turn001:2"])
    assert names == [{"iso": "sub/b.iso.png", "turn001:2": "sub/b.turn001.png"}]
    clash = [Source(tmp_path / "x" / "m.stl", found[2].rel), Source(tmp_path / "y" / "m.stl", found[2].rel)]
    with pytest.raises(BatchError, match="both be written"):
        name_outputs(clash, ["iso"])
    with pytest.raises(BatchError, match="no such file"):
        discover([tmp_path / "missing"])


def test_manifest_survives_a_torn_line_and_stale_temps_are_removed(tmp_path: Path) -> None:
    path = tmp_path / "m.jsonl"
    record = Record(source="/s", source_sha256="a", scene="b", view="iso", output="o.png", status="ok")
    with ManifestWriter(path) as writer:
        writer.append(record)
    with open(path, "ab") as handle:
        handle.write(b'{"source": "/s", "sour')  # a run killed mid-line
    assert list(read_records(path)) == ["o.png"]
    with ManifestWriter(path) as writer:
        writer.append(record.model_copy(update={"output": "p.png"}))
    assert list(read_records(path)) == ["o.png", "p.png"]
    temp = _write(tmp_path / "sub" / ".p.png.abc_12345.tmp", b"partial")
    keep = [_write(tmp_path / "sub" / "p.png", b"x"), _write(tmp_path / ".keep.tmp", b"x")]
    assert remove_stale_temps(tmp_path) == 1
    assert not temp.exists() and all(k.exists() for k in keep)


def test_cli_usage_errors_exit_2_and_render_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good = make_good(tmp_path / "src")[0]
    out = tmp_path / "out"
    for extra, message in [
        (["--views", "sideways"], "unknown view 'sideways'"),
        (["--size", "0"], "output.width"),
        (["--jobs", "0"], "--jobs must be at least 1"),
        ([str(tmp_path / "nothing")], "no such file or folder"),
    ]:
        assert main(["thumbs", str(good), *extra, "-o", str(out), "--no-progress"]) == 2
        assert message in capsys.readouterr().err
    assert not out.exists()


# ---------------------------------------------------------------------------- rendering runs


def test_every_format_failures_recorded_and_rerun_renders_nothing(tmp_path: Path) -> None:
    src, out = tmp_path / "src", tmp_path / "out"
    good, bad = make_good(src), make_bad(src)
    argv = ["thumbs", str(src), "-o", str(out), "--size", str(SIZE), "--jobs", "2", "--no-progress"]
    assert main(argv) == 1
    records = read_records(out / "manifest.jsonl")
    pngs = sorted(p.relative_to(out).as_posix() for p in out.rglob("*.png"))
    expected = sorted(p.relative_to(src).with_suffix(".png").as_posix() for p in good)
    assert pngs == expected
    for rel in expected:
        assert decode(out / rel).shape == (SIZE, SIZE, 3)
        assert records[rel].status == "ok" and records[rel].width == SIZE
        assert records[rel].source_sha256 is not None and len(records[rel].source_sha256) == 64
    for path in bad:
        record = records[path.relative_to(src).with_suffix(".png").as_posix()]
        assert record.status == "mesh_error" and record.reason, f"{path.name}: {record}"
        assert not (out / record.output).exists()
    assert "empty" in records["bad/empty.png"].reason
    before = {rel: (out / rel).stat().st_mtime_ns for rel in expected}
    summary = thumbnails([src], out, size=SIZE, jobs=1, progress=False)
    assert (summary.succeeded, summary.skipped, summary.failed) == (0, len(good), len(bad))
    assert {rel: (out / rel).stat().st_mtime_ns for rel in expected} == before
    # a changed source, a deleted and a damaged thumbnail are redone; nothing else is
    trimesh.creation.icosphere(subdivisions=2).export(src / "stl" / "ico_binary.stl")
    (out / "cone.png").unlink()
    (out / "cylinder.png").write_bytes((out / "cylinder.png").read_bytes()[:100])
    summary = thumbnails([src], out, size=SIZE, include=["*.stl", "*.ply", "*.obj"], progress=False)
    assert (summary.succeeded, summary.skipped, summary.failed) == (3, 1, 3)
    assert decode(out / "cylinder.png").shape == (SIZE, SIZE, 3)


def test_batch_pixels_equal_render_png(tmp_path: Path, renderer) -> None:  # type: ignore[no-untyped-def]
    """The worker pipeline (render and encode on two threads) makes what ``facet render`` makes."""
    from app.mesh import load_mesh
    from app.pipeline import render_png

    src, out = tmp_path / "src", tmp_path / "out"
    files = make_good(src)[:3]
    scene = Scene.model_validate({"output": {"width": 48, "height": 40}, "shading": "gouraud"})
    summary = thumbnails(files, out, scene=scene, views="front,turntable:3", progress=False)
    assert (summary.succeeded, summary.failed) == (12, 0)
    for path in files:
        mesh = load_mesh(path)
        for view, label in [("front", "front"), ("turn002:3", "turn002")]:
            expected = render_png(renderer, view_scene(scene, view), mesh).png
            actual = decode(out / f"{path.stem}.{label}.png")
            assert actual.shape == (40, 48, 3)
            assert np.array_equal(actual, np.asarray(Image.open(io.BytesIO(expected)))), path


def crashing_worker(*args: object) -> None:
    """A pool worker whose loader dies on files named crash*, and hangs on slow*."""
    original = batch_worker.read_source

    def read(job):  # type: ignore[no-untyped-def]
        name = Path(job.source).name
        if name.startswith("crash"):
            os.kill(os.getpid(), signal.SIGKILL)
        if name.startswith("slow"):
            time.sleep(60)
        return original(job)

    batch_worker.read_source = read
    batch_worker.worker_main(*args)  # type: ignore[arg-type]


def test_worker_crash_and_timeout_fail_only_their_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    src, out = tmp_path / "src", tmp_path / "out"
    data = trimesh.creation.icosphere(subdivisions=1).export(file_type="stl")
    names = ["a.stl", "b.stl", "crash.stl", "c.stl", "d.stl", "slow.stl", "e.stl"]
    for name in names:
        _write(src / name, data)
    monkeypatch.setattr(batch_local, "worker_main", crashing_worker)
    summary = thumbnails([src], out, size=32, jobs=2, timeout=3.0, progress=False)
    reasons = {f.output: f.reason for f in summary.failures}
    assert (summary.succeeded, summary.failed) == (5, 2), reasons
    assert reasons["crash.png"] == "the render worker died (signal SIGKILL)"
    assert reasons["slow.png"].startswith("timed out")
    for name in "abcde":
        assert decode(out / f"{name}.png").shape == (32, 32, 3)


def _alive_in_group(pgid: int) -> list[int]:
    alive = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
                alive.append(int(entry.name))
    return alive


def _wait_for_records(process: subprocess.Popen, manifest: Path, count: int) -> None:
    """Until the manifest has ``count`` complete lines or the run has ended (at most 60 s)."""
    deadline = time.monotonic() + 60
    while process.poll() is None and time.monotonic() < deadline:
        if manifest.exists() and manifest.read_bytes().count(b"\n") >= count:
            return
        time.sleep(0.005)


def _check_folder(out: Path, size: int) -> None:
    """What a reader sees after a kill: complete PNGs, the manifest, hidden temp files only."""
    for path in out.rglob("*"):
        if path.is_dir():
            continue
        if path.name == "manifest.jsonl":
            assert all(line["status"] in STATUSES for line in manifest_lines(path))
            continue
        if path.name.startswith(".") and path.name.endswith(".tmp"):
            continue
        assert path.suffix == ".png", f"unexpected file {path}"
        assert decode(path).shape == (size, size, 3), path


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc to see the workers die")
def test_sigkill_at_random_points_never_leaves_a_partial_png(tmp_path: Path) -> None:
    src, out, size, files = tmp_path / "src", tmp_path / "out", 40, 36
    base = [trimesh.creation.icosphere(subdivisions=2), trimesh.creation.capsule(count=(12, 12))]
    for i in range(files):
        folder = src / f"group{i % 3}"
        folder.mkdir(parents=True, exist_ok=True)
        mesh = base[i % 2].copy()
        mesh.apply_scale((1.0, 1.0 + 0.02 * i, 1.0))
        mesh.export(folder / f"m{i:02d}.{'stl' if i % 2 else 'ply'}")
    outputs = files * 4
    cmd = [sys.executable, "-m", "app.cli", "thumbs", str(src), "-o", str(out), "--size", str(size),
           "--views", "iso,top,side,front", "--jobs", "2", "--no-progress"]
    rng = random.Random(20261213)
    log = open(tmp_path / "runs.log", "ab")
    kills = mid_batch = 0
    manifest = out / "manifest.jsonl"
    for attempt in range(20):
        lines = len(manifest_lines(manifest)) if manifest.exists() else 0
        process = subprocess.Popen(cmd, cwd=REPO, stdout=log, stderr=log, start_new_session=True)
        try:
            if attempt % 2:  # at a random moment (start-up included)
                returncode: int | None = process.wait(timeout=rng.uniform(0.2, 2.0))
            else:  # at a random point of the work, whatever the machine's speed
                _wait_for_records(process, manifest, lines + rng.randint(1, 40))
                returncode = process.wait(timeout=rng.uniform(0.0, 0.05))
        except subprocess.TimeoutExpired:
            process.send_signal(signal.SIGKILL)
            process.wait()
            returncode, kills = None, kills + 1
            if manifest.exists():  # did it die with thumbnails done and to do?
                mid_batch += lines < len(manifest_lines(manifest)) < lines + outputs
        deadline = time.monotonic() + 10
        while _alive_in_group(process.pid) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert _alive_in_group(process.pid) == [], "workers outlived the killed batch"
        _check_folder(out, size)
        if returncode is not None:  # it finished before the kill: give the next run some work
            assert returncode == 0, (tmp_path / "runs.log").read_text()[-2000:]
            done = sorted(out.rglob("*.png"))
            for path in rng.sample(done, k=len(done) // 2):
                path.unlink()
    assert kills >= 10 and mid_batch >= 5, f"{kills} kills, {mid_batch} mid-batch: too short a batch"
    records = read_records(out / "manifest.jsonl")
    finished = {
        rel: ((out / rel).stat().st_ino, (out / rel).stat().st_mtime_ns)
        for rel, r in records.items()
        if r.status == "ok" and (out / rel).exists()
    }
    lines_before = len(manifest_lines(out / "manifest.jsonl"))
    result = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert f"{outputs - len(finished)} succeeded, {len(finished)} skipped, 0 failed" in result.stdout
    for rel, identity in finished.items():
        assert ((out / rel).stat().st_ino, (out / rel).stat().st_mtime_ns) == identity, rel
    assert len(manifest_lines(out / "manifest.jsonl")) == lines_before + outputs - len(finished)
    assert len(list(out.rglob("*.png"))) == outputs
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]
    _check_folder(out, size)


@pytest.fixture(scope="module")
def ray_cluster():  # type: ignore[no-untyped-def]
    """A local Ray cluster on 127.0.0.1 (2 CPUs, no dashboard), shut down after the module."""
    ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'facet[ray]')")
    saved = {k: os.environ.get(k) for k in ("RAY_USAGE_STATS_ENABLED", "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER")}
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # every Ray process on loopback
    ray.init(address="local", num_cpus=2, include_dashboard=False, _node_ip_address="127.0.0.1",
             log_to_driver=False)
    yield ray
    ray.shutdown()
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


def test_ray_engine_matches_local_pixel_for_pixel(tmp_path: Path, ray_cluster) -> None:  # type: ignore[no-untyped-def]
    src = tmp_path / "src"
    good, bad = make_good(src), make_bad(src)
    views = "iso,turntable:2"
    local = thumbnails([src], tmp_path / "local", size=SIZE, views=views, jobs=1, progress=False)
    remote = thumbnails([src], tmp_path / "ray", size=SIZE, views=views, jobs=2, engine="ray",
                        chunk_files=3, progress=False)
    again = thumbnails([src], tmp_path / "ray", size=SIZE, views=views, jobs=2, engine="ray", progress=False)
    count = 3 * len(good)
    assert (local.succeeded, local.failed) == (count, 3 * len(bad))
    assert (remote.succeeded, remote.skipped, remote.failed) == (count, 0, 3 * len(bad))
    assert (again.succeeded, again.skipped, again.failed) == (0, count, 3 * len(bad))
    local_pngs = sorted(p.relative_to(tmp_path / "local") for p in (tmp_path / "local").rglob("*.png"))
    ray_pngs = sorted(p.relative_to(tmp_path / "ray") for p in (tmp_path / "ray").rglob("*.png"))
    assert local_pngs == ray_pngs and len(local_pngs) == count
    for rel in local_pngs:
        a, b = decode(tmp_path / "local" / rel), decode(tmp_path / "ray" / rel)
        assert a.shape == b.shape == (SIZE, SIZE, 3)
        assert np.array_equal(a, b), f"{rel}: {np.count_nonzero(a != b)} channel values differ"
    ray_records = read_records(tmp_path / "ray" / "manifest.jsonl")
    for rel, record in read_records(tmp_path / "local" / "manifest.jsonl").items():
        other = ray_records[rel]
        assert (other.status, other.source_sha256, other.scene, other.view, other.png_sha256) == (
            record.status, record.source_sha256, record.scene, record.view, record.png_sha256)
        assert other.engine == "ray"
