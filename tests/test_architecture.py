"""The layers of DESIGN.md §1 hold, and breaking one fails with the import chain: import-linter on
the tree, and on copies of it with one rule broken on purpose. Size limits of the style guide."""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
GL_IMPORT = re.compile(r"^\s*(import moderngl|from moderngl|import glcontext|from glcontext)", re.M)


def lint_imports(root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(LINT_IMPORTS), "--config", str(root / "pyproject.toml"), "--no-cache"],
        cwd=root, env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"}, capture_output=True, text=True,
        timeout=120,
    )


def broken_copy(tmp_path: Path, module: str, line: str) -> Path:
    """app/ and pyproject.toml copied, with ``line`` appended to ``module``."""
    shutil.copytree(ROOT / "app", tmp_path / "app", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / module
    target.write_text(target.read_text() + f"\n{line}  # injected by tests/test_architecture.py\n")
    return tmp_path


def test_the_contracts_hold() -> None:
    run = lint_imports(ROOT)
    if run.returncode != 0:
        pytest.fail(run.stdout + run.stderr)
    assert "4 kept, 0 broken" in run.stdout


@pytest.mark.parametrize(
    ("module", "line", "contract", "chain"),
    [
        ("app/plan/view.py", "import moderngl", "No GL below app.gpu", "app.plan.view -> moderngl"),
        ("app/mesh/model.py", "import app.gpu.renderer", "No GL below app.gpu", "app.mesh.model -> app.gpu"),
        ("app/scene/contract.py", "import app.service.state", "Layers", "app.scene.contract -> app.service"),
        ("app/service/routes.py", "import app.gpu.renderer", "never app.gpu itself", "app.service.routes"),
        ("app/mesh/normals.py", "import app.mesh.model", "No import cycles", "app.mesh"),
    ],
)
def test_a_broken_rule_fails_with_its_chain(
    tmp_path: Path, module: str, line: str, contract: str, chain: str
) -> None:
    run = lint_imports(broken_copy(tmp_path, module, line))
    assert run.returncode != 0
    assert contract in run.stdout and "BROKEN" in run.stdout
    assert chain in run.stdout


def test_gl_is_imported_only_under_app_gpu() -> None:
    sources = (ROOT / "app").rglob("*.py")
    found = [str(p.relative_to(ROOT)) for p in sources if GL_IMPORT.search(p.read_text())]
    assert found
    assert [path for path in found if not path.startswith("app/gpu/")] == []


# style limits: modules under 300 lines, functions under 60, outside app/bench (argparse and
# measurement boilerplate); any exception is named here with its reason
FUNCTION_EXCEPTIONS: dict[str, str] = {}


def _sources() -> list[Path]:
    return [p for p in (ROOT / "app").rglob("*.py") if "app/bench" not in p.as_posix()]


def test_modules_and_functions_are_short() -> None:
    long_modules = [p for p in _sources() if len(p.read_text().splitlines()) > 300]
    assert not long_modules
    long_functions = []
    for path in _sources():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{path.relative_to(ROOT)}:{node.name}"
                if node.end_lineno - node.lineno + 1 > 60 and name not in FUNCTION_EXCEPTIONS:
                    long_functions.append(name)
    assert not long_functions


def test_app_modules_are_imported_at_the_top() -> None:
    """Imports of app's own modules inside functions hide the import graph; only the CLI's
    sub-command dispatch (importlib, so that ``facet render`` loads no FastAPI) is dynamic."""
    inner = []
    for path in (ROOT / "app").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for sub in ast.walk(node):
                if isinstance(sub, ast.ImportFrom) and (sub.level or (sub.module or "").startswith("app")):
                    inner.append(f"{path.relative_to(ROOT)}:{sub.lineno}")
    assert not inner


def test_every_package_is_installed() -> None:
    """A sub-package missing from pyproject's package list works in the editable checkout and is
    absent from the wheel (the Docker image): every folder of app/ with an __init__.py is listed."""
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "app").rglob("__init__.py")}
    assert found - listed == set()
