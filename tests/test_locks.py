"""The hash-locked requirements the Docker image installs (requirements/*.lock, docs/docker.md):
each covers the requirements of pyproject.toml it stands for, every pin satisfies their bounds, and
every pinned package carries sha256 hashes (pip --require-hashes refuses anything else)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import tomllib
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)")


def read_lock(text: str) -> dict[str, tuple[str, int]]:
    """package -> (pinned version, number of hashes) of a pip-compile lock's text."""
    pins: dict[str, tuple[str, int]] = {}
    current = None
    for line in text.splitlines():
        match = PIN.match(line)
        if match:
            current = canonicalize_name(match.group(1))
            pins[current] = (match.group(2), 0)
        elif current and line.strip().startswith("--hash=sha256:"):
            version, hashes = pins[current]
            pins[current] = (version, hashes + 1)
    return pins


def requirements_of(*extras: str) -> list[Requirement]:
    project = PYPROJECT["project"]
    listed = project["dependencies"] + [d for e in extras for d in project["optional-dependencies"][e]]
    return [r for r in map(Requirement, listed) if r.marker is None or r.marker.evaluate()]


LOCKS = {
    "docker.lock": requirements_of(),
    "docker-ray.lock": requirements_of("ray"),
    "build.lock": [Requirement(r) for r in PYPROJECT["build-system"]["requires"]],
}


def lock_problems(text: str, requirements: list[Requirement]) -> tuple[list[str], list[str], list[str]]:
    """(requirements the lock lacks, pins outside a requirement's bounds, pins without a hash)."""
    pins = read_lock(text)
    locked = {canonicalize_name(r.name): (r, pins.get(canonicalize_name(r.name))) for r in requirements}
    missing = [str(r) for r, pin in locked.values() if pin is None]
    outside = [f"{r} (locked {pin[0]})" for r, pin in locked.values()
               if pin is not None and not r.specifier.contains(pin[0], prereleases=True)]
    unhashed = [name for name, (_, hashes) in pins.items() if hashes == 0]
    return missing, outside, unhashed


@pytest.mark.parametrize("lock", sorted(LOCKS))
def test_the_lock_covers_its_requirements_with_hashes(lock):
    text = (ROOT / "requirements" / lock).read_text()
    assert lock_problems(text, LOCKS[lock]) == ([], [], [])
    assert len(read_lock(text)) >= len(LOCKS[lock])


def test_a_lock_that_lacks_a_package_or_breaks_a_bound_is_refused():
    text = (ROOT / "requirements" / "docker.lock").read_text()
    without_numpy = re.sub(r"(?ms)^numpy==.*?(?=^\S)", "", text)
    trimesh_too_new = re.sub(r"(?m)^trimesh==\S+", "trimesh==5.3.0", text)
    unhashed = re.sub(r"(?m)^(pillow==\S+) \\\n(    --hash=\S+ \\\n)*    --hash=\S+$", r"\1", text)
    requirements = LOCKS["docker.lock"]
    assert lock_problems(without_numpy, requirements)[0] == ["numpy>=1.24"]
    assert lock_problems(trimesh_too_new, requirements)[1] == ["trimesh<5.3,>=4.0 (locked 5.3.0)"]
    assert lock_problems(unhashed, requirements)[2] == ["pillow"]
