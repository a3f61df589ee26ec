"""A worker's warm-up on a plain install: no dev-only package (networkx, lxml: trimesh's 3MF writer
and reader need them) is importable, yet the warm-up logs no error and loads every format's sample.

It runs in a fresh subprocess whose meta-path hook refuses those imports, as a plain install
(`pip install facet`, the Docker image) would; the worker is the real one (app/pool/child.py),
with its GL context on this machine's backend."""

from __future__ import annotations

import json
import subprocess
import sys

from app.settings import FORMATS
from tests.server import ROOT

DEV_ONLY = ("networkx", "lxml")

PROBE = """
import importlib.abc, json, logging, sys
BLOCKED = set(sys.argv[1].split(","))

class NotInstalled(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r} (blocked: a plain install)", name=name)
        return None

sys.meta_path.insert(0, NotInstalled())
records = []
handler = logging.Handler()
handler.emit = lambda record: records.append((record.levelname, record.getMessage()))
logging.getLogger("facet").addHandler(handler)
logging.getLogger("facet").setLevel(logging.DEBUG)
from app.pool.child import RenderWorker, WorkerConfig
RenderWorker(WorkerConfig(None, 64 << 20, 64 << 20, 1_000_000, 1, 2048.0))
print(json.dumps({"records": records, "loaded": sorted(m for m in BLOCKED if m in sys.modules)}))
"""


def test_warm_up_logs_no_error_without_dev_packages_and_loads_every_sample():
    run = subprocess.run([sys.executable, "-c", PROBE, ",".join(DEV_ONLY)], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(run.stdout.splitlines()[-1])
    errors = [message for level, message in result["records"] if level in ("ERROR", "CRITICAL")]
    assert errors == []
    loaded = [m for _, m in result["records"] if m.startswith("warm-up: loaded the ")]
    assert loaded == [f"warm-up: loaded the {kind} sample" for kind in FORMATS]
    assert result["loaded"] == []


def test_the_probe_sees_a_failing_sample(tmp_path):
    # the check above can fail: with the 3MF reader broken the warm-up logs an error naming it
    broken = PROBE.replace("from app.pool.child import", "import app.mesh.samples as s\n"
                           "real = s.sample_bytes\n"
                           "s.sample_bytes = lambda k: (b'PK garbage', None) if k == '3mf' else real(k)\n"
                           "import app.pool.child as c; c.sample_bytes = s.sample_bytes\n"
                           "from app.pool.child import")
    run = subprocess.run([sys.executable, "-c", broken, ",".join(DEV_ONLY)], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert run.returncode == 0, run.stderr[-3000:]
    records = json.loads(run.stdout.splitlines()[-1])["records"]
    assert [m for level, m in records if level == "ERROR"] == ["warm-up failed: loading the 3mf sample"]
