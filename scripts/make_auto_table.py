"""Measure the error table that ``shading: "auto"`` predicts from; writes app/auto_table.json.

    .venv/bin/python scripts/make_auto_table.py [--size 256] [--out app/auto_table.json]

For the built-in icospheres 0-6 (normal turn θ from 37° down to 0.6° per face), each shading mode
is rendered (GL, one sample per pixel, infinite viewer, one directional light of intensity 1) and
compared with the analytic sphere (app.reference.analytic_sphere) over the pixels inside both
silhouettes, one pixel away from them (RMSE, 8-bit levels, clamp tone):

- diffuse[mode][θ]: Kd·Od = 1, Ks = 0, no ambient;
- specular[mode][θ][m]: Kd = 0, Ks·Os = 1, Phong specular with exponent m;

each the largest over three light directions (along the view, the default light, grazing).
``size_check`` repeats the default light at 128² and 512²: the error depends on θ, not on the
triangle size in pixels. The renders are deterministic; the numbers agree across GL drivers to
well under a level.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.auto import FEATURE_ANGLE, MODES, compute_features, max_smooth_dihedral  # noqa: E402
from app.bench._common import interior_mask, machine_info, shading_errors  # noqa: E402
from app.camera import orbit_direction  # noqa: E402
from app.meshes import face_normals, load_builtin, vertex_normals  # noqa: E402
from app.reference import analytic_sphere  # noqa: E402
from app.renderer import Renderer  # noqa: E402
from app.scene import Camera, DirectionalLight, Material, Normals, Output, Scene  # noqa: E402

LEVELS = range(7)
EXPONENTS = [0.0, 1.0, 3.0, 11.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, 10000.0]
CAMERA = Camera()
VIEW_DIR = tuple(float(c) for c in orbit_direction(CAMERA.azimuth, CAMERA.elevation))
LIGHT_DIRECTIONS = [VIEW_DIR, (-0.4, 0.6, 0.7), (0.9, -0.1, -0.4)]


def scene_for(material: Material, direction, size: int) -> Scene:
    return Scene(
        material=material,
        ambient=(0.0, 0.0, 0.0),
        lights=[DirectionalLight(direction=direction)],
        camera=CAMERA,
        output=Output(width=size, height=size, samples=1),
        viewer="infinite",
    )


def materials() -> list[tuple[str, float | None, Material]]:
    out: list[tuple[str, float | None, Material]] = [
        ("diffuse", None, Material(ka=0.0, kd=1.0, ks=0.0, diffuse_color=(1, 1, 1)))
    ]
    for m in EXPONENTS:
        out.append(("specular", m, Material(ka=0.0, kd=0.0, ks=1.0, m=m, specular_color=(1, 1, 1))))
    return out


def calibrate_k(meshes) -> float:
    """K: the 95th percentile over icosphere faces (levels 1-6) of vertex-normal turn / dihedral,
    so that on a smooth, evenly tessellated surface theta_geo is the vertex-normal turn."""
    ratios = []
    for mesh in meshes[1:]:
        fn, _ = face_normals(mesh.vertices, mesh.faces)
        _, vn, vf = vertex_normals(mesh)
        turn = np.degrees(np.arccos(np.clip(np.abs(np.einsum("fkc,fc->fk", vn[vf], fn)), 0, 1))).max(axis=1)
        dihedral = max_smooth_dihedral(mesh.faces, fn, FEATURE_ANGLE)
        ratios.append(turn[dihedral > 0] / dihedral[dihedral > 0])
    return float(np.percentile(np.concatenate(ratios), 95))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--out", default=str(ROOT / "app" / "auto_table.json"))
    args = parser.parse_args(argv)
    start = time.perf_counter()
    renderer = Renderer()
    meshes = [load_builtin(f"icosphere{level}") for level in LEVELS]
    k = calibrate_k(meshes)
    theta = [float(compute_features(mesh, Normals(), k).theta_geo.mean()) for mesh in meshes]
    print(f"K = {k:.3f}; theta per level: {', '.join(f'{t:.2f}' for t in theta)} deg")

    diffuse = {mode: np.zeros(len(meshes)) for mode in MODES}
    specular = {mode: np.zeros((len(meshes), len(EXPONENTS))) for mode in MODES}
    for direction in LIGHT_DIRECTIONS:
        for kind, m, material in materials():
            scene = scene_for(material, direction, args.size)
            truth = analytic_sphere(scene)
            for i, mesh in enumerate(meshes):
                for mode in MODES:
                    frame = renderer.render(scene, mesh, shading=mode)
                    rmse, _ = shading_errors(frame.rgb, truth.rgb, interior_mask(frame.alpha, truth.alpha))
                    if kind == "diffuse":
                        diffuse[mode][i] = max(diffuse[mode][i], rmse)
                    else:
                        j = EXPONENTS.index(float(m or 0.0))
                        specular[mode][i, j] = max(specular[mode][i, j], rmse)

    size_check = []
    for size in (128, args.size, 512):
        for kind, m, material in materials()[:5:4]:  # diffuse and m = 11
            scene = scene_for(material, LIGHT_DIRECTIONS[1], size)
            truth = analytic_sphere(scene)
            for level, mesh in zip(LEVELS, meshes, strict=True):
                for mode in MODES:
                    frame = renderer.render(scene, mesh, shading=mode)
                    rmse, _ = shading_errors(frame.rgb, truth.rgb, interior_mask(frame.alpha, truth.alpha))
                    size_check.append(
                        {
                            "size": size,
                            "term": kind,
                            "m": m,
                            "level": level,
                            "mode": mode,
                            "rmse": round(rmse, 4),
                        }
                    )

    order = np.argsort(theta)  # ascending theta: level 6 first
    table = {
        "version": 1,
        "generated_by": "scripts/make_auto_table.py",
        "metric": "RMSE in 8-bit levels (clamp) vs the analytic sphere, inside both silhouettes, 1 px away",
        "size": args.size,
        "samples": 1,
        "camera": CAMERA.model_dump(mode="json"),
        "light_directions": [list(d) for d in LIGHT_DIRECTIONS],
        "machine": machine_info(renderer),
        "k_dihedral": round(k, 4),
        "levels": [int(LEVELS[i]) for i in order],
        "theta": [0.0] + [round(theta[i], 4) for i in order],
        "m": EXPONENTS,
        "diffuse": {mode: [0.0] + [round(float(diffuse[mode][i]), 4) for i in order] for mode in MODES},
        "specular": {
            mode: [[0.0] * len(EXPONENTS)] + [[round(float(v), 4) for v in specular[mode][i]] for i in order]
            for mode in MODES
        },
        "size_check": size_check,
    }
    Path(args.out).write_text(json.dumps(table, indent=1) + "\n")
    print(f"wrote {args.out} in {time.perf_counter() - start:.1f} s")
    for mode in MODES:
        print(f"diffuse {mode:8s}", " ".join(f"{v:7.2f}" for v in table["diffuse"][mode]))
    for mode in MODES:
        print(f"spec m=11 {mode:8s}", " ".join(f"{row[3]:7.2f}" for row in table["specular"][mode]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
