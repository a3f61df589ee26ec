"""The Ray engine on Ray Data, on a simulated multi-node cluster on 127.0.0.1 (ray.cluster_utils:
a head with no CPU, so every actor runs on one of two worker nodes): one record per input, the
same PNGs as the local engine, no mesh bytes read by the driver, a node lost mid-run, a driver
killed half-way, a mesh that kills its render worker. One cluster for the module (it takes
~20 s to start on a loaded 2-core machine)."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import trimesh

from app.batch import plan as batch_plan
from app.batch import ray_engine
from app.batch import stages as batch_stages
from app.batch.manifest import read_records
from app.batch.runner import thumbnails
from app.common.supervision import WORKER_ATTEMPTS
from tests.batch.test_batch import decode, make_good
from tests.mesh.test_materials import TWO_MTL, TWO_OBJ

# read when Ray is imported: every Ray process of the simulated cluster on loopback, no usage stats
os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'facet[ray]')")
pytest.importorskip("ray.data", reason="Ray Data needs pandas and pyarrow (pip install 'facet[ray]')")

SIZE = 48
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def cluster() -> Any:
    """A head node with 0 CPUs and two worker nodes of 1 CPU each, all on 127.0.0.1."""
    from ray.cluster_utils import Cluster

    simulated = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 0, "node_ip_address": "127.0.0.1", "include_dashboard": False})
    for _ in range(2):
        simulated.add_node(num_cpus=1, node_ip_address="127.0.0.1")
    ray.init(address=simulated.address, log_to_driver=False)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # CrashingRenderer travels
    yield simulated
    ray.shutdown()
    simulated.shutdown()


def mixed_inputs(folder: Path, copies: int = 4) -> tuple[Path, list[str], str, str]:
    """A list file naming ``7 * copies`` good meshes in every format, ``copies`` OBJs with their
    MTL beside them, one corrupt STL and one missing file; returns (list, good lines, corrupt, missing)."""
    lines: list[str] = []
    for copy in range(copies):
        part = folder / f"part{copy}"
        for path in make_good(part):
            mesh_scale = 1.0 + 0.1 * copy  # different content in each copy
            if path.suffix == ".stl":
                path.write_bytes(trimesh.load(path).apply_scale(mesh_scale).export(file_type="stl"))
            lines.append(path.relative_to(folder).as_posix())
        (part / "mtl").mkdir()
        (part / "mtl" / "two.obj").write_text(TWO_OBJ)
        (part / "mtl" / "two.mtl").write_text(TWO_MTL.replace("0.9", f"0.{9 - copy}"))
        lines.append(f"part{copy}/mtl/two.obj")
    good = list(lines)
    stl = trimesh.creation.icosphere(subdivisions=1).export(file_type="stl")
    (folder / "corrupt.stl").write_bytes(stl[: len(stl) // 2 + 13])
    lines += ["corrupt.stl", "missing/gone.stl"]
    listing = folder / "inputs.txt"
    listing.write_text("# inputs\n" + "\n".join(lines) + "\n")
    return listing, good, "corrupt.png", "missing/gone.png"


def png_name(line: str) -> str:
    return str(Path(line).with_suffix(".png").as_posix())


def test_cluster_one_record_per_input_same_pngs_as_local_no_mesh_read_by_driver(
    tmp_path: Path, cluster: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    listing, good, corrupt, missing = mixed_inputs(tmp_path / "in")
    local = thumbnails([], tmp_path / "local", size=SIZE, from_list=listing, progress=False)
    driver_reads: list[str] = []

    def refuse(name: str) -> Any:
        def read(*args: Any, **kwargs: Any) -> Any:
            driver_reads.append(name)
            raise AssertionError(f"the driver called {name}")
        return read

    # the actors run in processes Ray started (not forked from here): these patches are the driver's only
    monkeypatch.setattr(batch_stages, "read_source", refuse("read_source"))
    monkeypatch.setattr(batch_plan, "gather", refuse("gather"))
    monkeypatch.setattr(batch_plan, "open_mesh_file", refuse("open_mesh_file"))
    remote = thumbnails([], tmp_path / "ray", size=SIZE, from_list=listing, jobs=2, engine="ray",
                        chunk_files=4, progress=False)
    assert driver_reads == []
    assert (local.succeeded, local.failed) == (remote.succeeded, remote.failed) == (len(good), 2)
    records = read_records(tmp_path / "ray" / "manifest.jsonl")
    assert sorted(records) == sorted([*map(png_name, good), corrupt, missing])  # one record per input
    lines = (tmp_path / "ray" / "manifest.jsonl").read_text().splitlines()
    assert len(lines) == len(records)
    assert (records[corrupt].status, records[missing].status) == ("mesh_error", "read_failed")
    local_records = read_records(tmp_path / "local" / "manifest.jsonl")
    for rel in map(png_name, good):
        record = records[rel]
        assert record.status == "ok" and record.engine == "ray", record
        assert decode(tmp_path / "ray" / rel).shape == (SIZE, SIZE, 3)
        assert (tmp_path / "ray" / rel).read_bytes() == (tmp_path / "local" / rel).read_bytes(), rel
        assert record.png_sha256 == local_records[rel].png_sha256


class CrashingRenderer(ray_engine.Renderer):
    """A Renderer whose render worker is SIGKILLed by any file named crash* (each attempt on such a
    file appends a line to ``<file>.attempts`` first) and hangs on slow* files."""

    def __init__(self, *args: Any, **kwargs: Any):
        original = batch_stages.read_source

        def read(job: Any) -> Any:
            if Path(job.source).name.startswith("crash"):
                with open(job.source + ".attempts", "a") as log:
                    log.write(f"{os.getpid()}\n")
                os.kill(os.getpid(), signal.SIGKILL)
            if Path(job.source).name.startswith("slow"):
                time.sleep(60)
            return original(job)

        batch_stages.read_source = read  # the render worker is forked from this actor: it inherits this
        super().__init__(*args, **kwargs)


def test_a_mesh_that_kills_or_outlasts_its_worker_fails_after_bounded_attempts(
    tmp_path: Path, cluster: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    src = tmp_path / "src"
    src.mkdir()
    data = trimesh.creation.icosphere(subdivisions=1).export(file_type="stl")
    for name in ["a.stl", "b.stl", "crash.stl", "c.stl", "d.stl", "slow.stl", "e.stl"]:
        (src / name).write_bytes(data)
    monkeypatch.setattr(ray_engine, "Renderer", CrashingRenderer)
    summary = thumbnails([src], tmp_path / "out", size=32, jobs=2, engine="ray", chunk_files=3,
                         timeout=3.0, progress=False)
    reasons = {f.output: f.reason for f in summary.failures}
    assert (summary.succeeded, summary.failed) == (5, 2), reasons
    assert reasons["crash.png"] == "the render worker died (signal SIGKILL)"
    assert reasons["slow.png"] == "timed out: no result within 3 s"
    attempts = (src / "crash.stl.attempts").read_text().splitlines()
    assert 1 <= len(attempts) <= WORKER_ATTEMPTS, attempts
    records = read_records(tmp_path / "out" / "manifest.jsonl")
    assert (records["crash.png"].status, records["slow.png"].status) == ("render_failed", "timeout")
    for name in "abcde":
        assert decode(tmp_path / "out" / f"{name}.png").shape == (32, 32, 3)


def wait_for_lines(manifest: Path, count: int, timeout: float, alive: Any) -> int:
    """Until the manifest has ``count`` complete lines (or ``alive()`` is false, or ``timeout`` s)."""
    deadline = time.monotonic() + timeout
    lines = 0
    while time.monotonic() < deadline and alive():
        lines = manifest.read_bytes().count(b"\n") if manifest.exists() else 0
        if lines >= count:
            break
        time.sleep(0.05)
    return lines


def test_a_node_removed_mid_run_the_run_completes(tmp_path: Path, cluster: Any) -> None:
    listing, good, corrupt, missing = mixed_inputs(tmp_path / "in", copies=4)
    out = tmp_path / "out"
    summary: list[Any] = []
    run = threading.Thread(target=lambda: summary.append(thumbnails(
        [], out, size=SIZE, from_list=listing, jobs=2, engine="ray", chunk_files=2, progress=False)))
    run.start()
    seen = wait_for_lines(out / "manifest.jsonl", 4, 240, run.is_alive)
    victim = next(node for node in cluster.worker_nodes)
    cluster.remove_node(victim)  # its actor dies with whatever batch it held
    replacement = cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")  # as an autoscaler would
    run.join(timeout=300)
    assert not run.is_alive() and summary, "the run did not finish after a node was removed"
    assert seen < len(good) + 2, "the run ended before the node was removed: nothing was tested"
    records = read_records(out / "manifest.jsonl")
    assert sorted(records) == sorted([*map(png_name, good), corrupt, missing])
    for rel in map(png_name, good):  # a batch rendered twice wrote the same bytes (and one record)
        assert records[rel].status == "ok", records[rel]
        assert hashlib.sha256((out / rel).read_bytes()).hexdigest() == records[rel].png_sha256, rel
    lines = (out / "manifest.jsonl").read_text().splitlines()
    assert len(lines) == len(records), "an input was recorded twice"
    assert replacement in cluster.worker_nodes


def test_a_driver_killed_half_way_reruns_at_most_about_half(tmp_path: Path, cluster: Any) -> None:
    listing, good, _corrupt, _missing = mixed_inputs(tmp_path / "in", copies=4)
    total = len(good) + 2
    out = tmp_path / "out"
    command = [sys.executable, "-m", "app.cli", "thumbs", "--from-list", str(listing), "-o", str(out),
               "--size", str(SIZE), "--engine", "ray", "--address", cluster.address, "--jobs", "2",
               "--chunk", "2", "--no-progress"]
    driver = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    done = wait_for_lines(out / "manifest.jsonl", total // 2, 240, lambda: driver.poll() is None)
    driver.send_signal(signal.SIGKILL)
    driver.wait()
    assert done >= total // 2, driver.stderr.read().decode()[-2000:] if driver.stderr else ""
    before = read_records(out / "manifest.jsonl")
    rerun = thumbnails([], out, size=SIZE, from_list=listing, jobs=2, engine="ray", chunk_files=2,
                       progress=False)
    assert rerun.skipped == sum(r.status == "ok" for r in before.values())
    rendered = rerun.succeeded + rerun.failed
    assert rendered <= 0.55 * total, (rendered, total)
    assert rerun.skipped + rerun.succeeded == len(good)
