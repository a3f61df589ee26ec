"""scripts/gpu-check, on a machine without a GPU: its plan names real test paths and commands the
facet CLI accepts, a short real run passes and summarises, and --require-gpu refuses a software
renderer loudly (exit 3). On the device it runs as `scripts/gpu-check` (see docs/performance.md)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import time
from importlib.machinery import SourceFileLoader
from pathlib import Path

import pytest

from app.bench.peers import load_runner
from app.cli.main import make_parser

REPO = Path(__file__).resolve().parent.parent
SCRIPT = REPO / "scripts" / "gpu-check"


def _load_script():
    loader = SourceFileLoader("facet_gpu_check", str(SCRIPT))
    spec = importlib.util.spec_from_loader(loader.name, loader)
    assert spec is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[loader.name] = module  # dataclasses look their module up by name
    loader.exec_module(module)
    return module


gpu_check = _load_script()


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("OUT", "FACET_PYTHON")}
    return subprocess.run([str(SCRIPT), "--python", sys.executable, *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _plan(*args: str) -> dict:
    done = _run("--dry-run", "--json", *args)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(done.stdout)


def test_script_is_executable_python_with_a_shebang() -> None:
    assert os.access(SCRIPT, os.X_OK)
    assert SCRIPT.read_text().startswith("#!/usr/bin/env python3\n")


def test_the_plan_runs_the_gl_suites_on_egl_with_the_readback8_tests() -> None:
    plan = _plan()
    assert [s["name"] for s in plan["steps"]] == ["tests", "peers", "accuracy"]
    assert plan["missing_tests"] == []
    tests = plan["steps"][0]
    assert tests["argv"][:3] == [sys.executable, "-m", "pytest"]
    paths = [a for a in tests["argv"] if a.startswith("tests")]
    assert paths == ["tests/gpu", "tests/test_golden.py"]  # the Makefile's GL_SUITES
    assert all((REPO / p).exists() for p in paths)
    assert (REPO / "tests" / "gpu" / "test_readback8.py").is_file()  # inside tests/gpu
    for step in plan["steps"]:
        assert step["env"]["FACET_GL_BACKEND"] == "egl"


def test_the_planned_bench_commands_parse_with_the_real_cli() -> None:
    runner = load_runner()
    plan = _plan("--peers", "facet,floor")
    steps = {s["name"]: s for s in plan["steps"]}
    for name in ("peers", "accuracy"):
        argv = steps[name]["argv"]
        assert argv[1:3] == ["-m", "app.cli"]
        args = make_parser(extensions="bench").parse_args(argv[3:])  # exits 2 on an unknown option
        assert args.command == "bench"
    peers = make_parser(extensions="bench").parse_args(steps["peers"]["argv"][3:])
    assert peers.peers == "facet,floor" and peers.parts == "warm,batch"
    assert set(peers.parts.split(",")) <= set(runner.PARTS)
    assert peers.meshes == "ico1k,teapot6k,ico100k" and set(peers.meshes.split(",")) <= set(runner.MESHES)
    assert peers.sizes == "256,1024"
    accuracy = make_parser(extensions="bench").parse_args(steps["accuracy"]["argv"][3:])
    assert accuracy.quick and accuracy.backend == "egl"


def test_default_peers_add_the_bench_venv_ones_only_when_it_exists() -> None:
    argv = _plan("--steps", "peers")["steps"][0]["argv"]
    peers = argv[argv.index("--peers") + 1].split(",")
    expected = ["facet", "floor"] + (["pyrender", "vtk", "f3d"] if gpu_check.bench_python() else [])
    assert peers == expected
    assert set(peers) <= set(load_runner().RUNNERS)


def test_steps_keep_their_order_and_bad_ones_are_refused() -> None:
    plan = _plan("--steps", "accuracy,tests", "--quick")
    assert [s["name"] for s in plan["steps"]] == ["tests", "accuracy"]
    assert _run("--dry-run", "--steps", "tests,render").returncode == 2
    missing = _run("--dry-run", "--tests", "tests/gpu/test_no_such_file.py")
    assert missing.returncode == 4 and "MISSING test path: tests/gpu/test_no_such_file.py" in missing.stdout


def test_a_short_real_run_passes_and_prints_one_summary(tmp_path: Path) -> None:
    out = tmp_path / "out"
    done = _run("--no-require-gpu", "--steps", "tests,accuracy", "--tests", "tests/gpu/test_readback8.py",
                "--budget-s", "150", "--out", str(out), timeout=200)
    text = done.stdout
    assert done.returncode == 0, text + done.stderr
    assert text.count("gpu-check summary") == 1
    assert "GL_RENDERER" in text and "GL_VERSION" in text
    line = next(x for x in text.splitlines() if x.strip().startswith("tests/gpu/test_readback8.py"))
    assert " passed, 0 failed" in line
    assert "fastest sphere configuration" in text and "RESULT     PASS (exit 0)" in text
    files = sorted(p.name for p in out.iterdir())
    assert len(files) <= 8 and all(p.is_file() for p in out.iterdir())  # what $OUT brings back
    assert {"summary.txt", "summary.json", "tests.log", "accuracy.log", "results.tar.gz"} <= set(files)
    summary = json.loads((out / "summary.json").read_text())
    assert [(s["name"], s["status"]) for s in summary["steps"]] == [("tests", "ok"), ("accuracy", "ok")]
    assert summary["steps"][0]["extra"]["counts"]["failed"] == 0
    assert (out / "summary.txt").read_text() == text[text.index("\n" + "=" * 30) :]


def test_require_gpu_refuses_a_software_renderer_loudly(tmp_path: Path) -> None:
    done = _run("--require-gpu", "--out", str(tmp_path), timeout=120)
    summary = json.loads((tmp_path / "summary.json").read_text())
    if summary.get("gl") and gpu_check.software_renderer(summary["gl"]) is None:
        pytest.skip(f"GL here is the NVIDIA GPU ({summary['gl']['renderer']}): nothing to refuse")
    assert done.returncode == 3, done.stdout
    assert "gpu-check: FAIL: --require-gpu" in done.stdout
    assert "RESULT     FAIL (exit 3)" in done.stdout
    assert all(s["status"] == "not run" for s in summary["steps"])


def test_a_missing_interpreter_is_named(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k != "OUT"}
    done = subprocess.run([str(SCRIPT), "--python", str(tmp_path / "no-python"), "--no-require-gpu",
                           "--out", str(tmp_path)], cwd=REPO, env=env, capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 4
    assert "does not run" in done.stdout and "--prepare-kit" in done.stdout


def test_software_renderers_are_recognised() -> None:
    llvmpipe = {"vendor": "Mesa/X.org", "renderer": "llvmpipe (LLVM 15.0.6, 256 bits)"}
    nvidia = {"vendor": "NVIDIA Corporation", "renderer": "NVIDIA H100 80GB HBM3/PCIe/SSE2"}
    assert "software" in gpu_check.software_renderer(llvmpipe)
    assert "not NVIDIA" in gpu_check.software_renderer({"vendor": "AMD", "renderer": "Radeon"})
    assert gpu_check.software_renderer(nvidia) is None


def test_a_step_past_its_time_is_ended_with_what_it_started(tmp_path: Path) -> None:
    """The bench starts its measured processes in sessions of their own; a time-out ends them too."""
    log = tmp_path / "step.log"
    child = ("import subprocess, sys, time; p = subprocess.Popen([sys.executable, '-c', "
             "'import time; time.sleep(60)'], start_new_session=True); print(p.pid, flush=True); "
             "time.sleep(60)")
    start = time.monotonic()
    rc, wall, _ = gpu_check.run_bounded([sys.executable, "-c", child], dict(os.environ), 2.0, log)
    # a 2 s budget: ended at about 2 s (plus a Python start-up), so 15 s and 20 s are hang guards
    # (a step that was never ended would run its 60 s), with 7x margin on a loaded 2-core machine
    assert rc is None and wall < 15 and time.monotonic() - start < 20
    grandchild = int(log.read_text().split()[0])
    for _ in range(50):
        state = Path(f"/proc/{grandchild}/stat")
        if not state.exists() or state.read_text().rsplit(")", 1)[1].split()[0] == "Z":
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"process {grandchild} outlived the step")


def test_junit_counts_per_file(tmp_path: Path) -> None:
    report = tmp_path / "junit.xml"
    report.write_text(
        '<testsuites><testsuite name="pytest">'
        '<testcase classname="tests.gpu.test_readback8" name="a"/>'
        '<testcase classname="tests.gpu.test_readback8.TestEdges" name="b"><failure message="x"/></testcase>'
        '<testcase classname="tests.test_golden" name="c"><skipped/></testcase>'
        '<testcase classname="tests.test_golden" name="d"><error message="y"/></testcase>'
        "</testsuite></testsuites>"
    )
    totals, files = gpu_check.junit_counts(report)
    assert totals == {"passed": 1, "failed": 1, "errors": 1, "skipped": 1}
    assert files["tests/gpu/test_readback8.py"] == {"passed": 1, "failed": 1, "errors": 0, "skipped": 0}
    assert files["tests/test_golden.py"] == {"passed": 0, "failed": 0, "errors": 1, "skipped": 1}
