#!/usr/bin/env python3
"""Remove each numerical guard, and each term of the model, in turn and show which tests then fail.

Every guard (DESIGN.md section 4) and every term of the illumination model (section 2) must be
caught by at least one test. Mutations happen in a temporary copy of the
tree (app/, shaders/, meshes/, tests/), never in the working tree.
Usage: .venv/bin/python scripts/check_guards.py [--tests tests/test_extremes.py ...]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# (name, file, the guarded text, the text without the guard)
GUARDS = [
    ("stable specular (|R-V|^2/2 + exp/log)", "shaders/lighting.glsl", "#ifdef NAIVE_SPECULAR\n", "#if 1\n"),
    ("ln(1-x) series for small x", "shaders/lighting.glsl", "if (x < 0.03) {", "if (false) {"),
    ("no specular beyond 90 degrees (x >= 1)", "shaders/lighting.glsl", "if (x >= 1.0) return 0.0;", ""),
    ("zero half-vector (L = -V)", "shaders/lighting.glsl", "if (dot(h, h) <= 1e-12) return 0.0;", ""),
    ("no light where N.L <= 0", "shaders/lighting.glsl", "if (n_dot_l <= 0.0) return vec3(0.0);", ""),
    (
        "attenuation min(1, .) without 1/0",
        "shaders/lighting.glsl",
        "return denom <= 1.0 ? 1.0 : 1.0 / denom;",
        "return 1.0 / denom;",
    ),
    (
        "safe_normalize (V at the eye, L at the light)",
        "shaders/lighting.glsl",
        "return l2 > TINY2 ? v * inversesqrt(l2) : fallback;",
        "return v * inversesqrt(l2);",
    ),
    ("cancelling interpolated normals", "shaders/lighting.glsl", "if (l2 > TINY2) {", "if (true) {"),
    (
        "degenerate faces get a zero normal",
        "app/normals.py",
        "normals[ok] = c[ok] / length[ok, None]",
        "normals = c / length[:, None]",
    ),
    (
        "vertex normal fallback where normals cancel",
        "app/normals.py",
        "return np.where(ok[:, None], unit, fallback)",
        "return s / np.linalg.norm(s, axis=1, keepdims=True)",
    ),
    (
        "normalize on an all-black image",
        "app/tone.py",
        "mapped = rgb / peak if peak > 0.0 else rgb",
        "mapped = rgb / peak",
    ),
]

# each term of the model removed or changed
TERMS = [
    ("ambient term", "shaders/lighting.glsl", "vec3 I = u_ambient_term;", "vec3 I = vec3(0.0);"),
    ("diffuse term", "shaders/lighting.glsl", "vec3 c = u_diffuse_color * n_dot_l;", "vec3 c = vec3(0.0);"),
    (
        "Phong specular (R.V)",
        "shaders/lighting.glsl",
        "c += u_specular_color * specular_factor(N, L, V, n_dot_l, false);",
        "c += u_specular_color * specular_factor(N, L, V, n_dot_l, true);",
    ),
    (
        "Blinn specular (N.H)",
        "shaders/lighting.glsl",
        "c += u_specular_color * specular_factor(N, L, V, n_dot_l, true);",
        "c += u_specular_color * specular_factor(N, L, V, n_dot_l, false);",
    ),
    (
        "specular colour Os (not Od)",
        "app/gpu/renderer.py",
        '"u_specular_color": tuple(lighting.specular_color),',
        '"u_specular_color": tuple(lighting.diffuse_color),',
    ),
    (
        "point-light attenuation",
        "shaders/lighting.glsl",
        "float f = attenuation(u_lights[i].attenuation.xyz, d * u_distance_scale);",
        "float f = 1.0;",
    ),
    (
        "several lights sum",
        "shaders/lighting.glsl",
        "I += light_contribution(N, u_lights[i].position.xyz, V, u_lights[i].color.rgb);",
        "I = u_ambient_term + light_contribution(N, u_lights[i].position.xyz, V, u_lights[i].color.rgb);",
    ),
    (
        "local viewer",
        "shaders/lighting.glsl",
        "#elif defined(VIEWER_LOCAL)\n    V = safe_normalize(u_eye - P, N);",
        "#elif defined(VIEWER_LOCAL)\n    V = u_view_dir;",
    ),
    ("depth cue", "shaders/mesh.frag", "I = s * I + (1.0 - s) * u_cue_color;", "I = I;"),
    ("normalize tone", "app/tone.py", "mapped = rgb / peak if peak > 0.0 else rgb", "mapped = rgb"),
    (
        "log tone",
        "app/tone.py",
        "mapped = np.log1p(output.log_k * scaled) / np.log1p(output.log_k)",
        "mapped = scaled",
    ),
    ("16-bit output", "app/tone.py", "top = 255.0 if bits == 8 else 65535.0", "top = 255.0"),
    ("transparent background", "app/tone.py", "if output.transparent:", "if False:"),
]


def _copy_tree(dest: Path) -> None:
    """app/ with its data packages laid out as installed (app/glsl, app/mesh_data), and tests/."""
    shutil.copytree(ROOT / "app", dest / "app", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(ROOT / "shaders", dest / "app" / "glsl")
    shutil.copytree(ROOT / "meshes", dest / "app" / "mesh_data")
    shutil.copytree(ROOT / "tests", dest / "tests", ignore=shutil.ignore_patterns("__pycache__", "_failures"))
    shutil.copy(ROOT / "pyproject.toml", dest / "pyproject.toml")


_COPIED = {"shaders/": "app/glsl/", "meshes/": "app/mesh_data/"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    suites = ["tests/test_extremes.py", "tests/test_glsl.py", "tests/test_model.py", "tests/test_tone.py"]
    parser.add_argument("--tests", nargs="*", default=suites)
    args = parser.parse_args()
    uncaught = 0
    work = Path(tempfile.mkdtemp(prefix="facet-guards-"))
    _copy_tree(work)
    env = {**os.environ, "PYTHONPATH": str(work)}
    for name, file, guarded, unguarded in GUARDS + TERMS:
        for source, copied in _COPIED.items():
            file = file.replace(source, copied) if file.startswith(source) else file
        path = work / file
        original = path.read_text()
        if original.count(guarded) != 1:
            print(f"?? {name}: guard text not found once in {file}")
            uncaught += 1
            continue
        path.write_text(original.replace(guarded, unguarded))
        try:
            run = subprocess.run(
                [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *args.tests],
                cwd=work,
                env=env,
                capture_output=True,
                text=True,
                timeout=900,
            )
        finally:
            path.write_text(original)
        failed = [line.split(" ")[1] for line in run.stdout.splitlines() if line.startswith("FAILED")]
        if run.returncode == 0:
            uncaught += 1
            print(f"NOT CAUGHT  {name}")
        else:
            print(f"caught      {name}: {failed[0] if failed else run.stdout.strip().splitlines()[-1]}")
    shutil.rmtree(work, ignore_errors=True)
    return 1 if uncaught else 0


if __name__ == "__main__":
    sys.exit(main())
