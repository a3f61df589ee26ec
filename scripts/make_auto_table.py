"""Measure the error table that ``shading: "auto"`` predicts from; writes app/auto_table.json.

    .venv/bin/python scripts/make_auto_table.py [--size 256] [--out app/auto_table.json]

For the built-in icospheres 0-6 (normal turn θ from 37° down to 0.6° per face), each shading mode
is rendered (GL, one sample per pixel, infinite viewer, one directional light of intensity 1) and
compared with the analytic sphere (app.reference.analytic_sphere) over the pixels inside both
silhouettes, one pixel away from them (RMSE, 8-bit levels, clamp tone):

- diffuse[mode][angle][θ]: Kd·Od = 1, Ks = 0, no ambient;
- specular[mode][angle][θ][m]: Kd = 0, Ks·Os = 1, Phong specular with exponent m;

for lights at 0-150° from the view direction (``light_angle``). ``size_check`` repeats the 60°
light at 128², 256² and 512²: the error depends on θ, not on the triangle size in pixels. The
renders are deterministic; across GL drivers the numbers agree to well under a level.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from app.bench._common import interior_mask, machine_info, shading_errors  # noqa: E402
from app.gpu import GLRenderer  # noqa: E402
from app.mesh import Mesh, face_normals, load_builtin, mesh_from_arrays, vertex_normals  # noqa: E402
from app.oracle import analytic_sphere, render_reference  # noqa: E402
from app.plan import orbit_direction  # noqa: E402
from app.plan.auto import (  # noqa: E402
    DEFAULT_SAFETY,
    FEATURE_ANGLE,
    MODES,
    compute_features,
    max_smooth_dihedral,
    predict,
    use_table,
)
from app.scene import Camera, DirectionalLight, Material, Normals, Output, Scene  # noqa: E402

LEVELS = range(7)
EXPONENTS = [0.0, 1.0, 3.0, 11.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, 10000.0]
CAMERA = Camera()
VIEW_DIR = tuple(float(c) for c in orbit_direction(CAMERA.azimuth, CAMERA.elevation))
LIGHT_ANGLES = [0.0, 30.0, 60.0, 90.0, 120.0, 150.0]  # degrees between L and the view direction V


def light_direction(angle: float) -> tuple[float, float, float]:
    """V rotated by ``angle`` degrees about the diagonal of the camera's right and up axes."""
    v = np.asarray(VIEW_DIR)
    right = np.cross(-v, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, -v)
    axis = (right + up) / np.linalg.norm(right + up)
    a = np.radians(angle)
    d = v * np.cos(a) + np.cross(axis, v) * np.sin(a) + axis * np.dot(axis, v) * (1 - np.cos(a))
    return (float(d[0]), float(d[1]), float(d[2]))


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


# -- validation: the safety factor, on meshes neither in the table nor in tests/test_auto.py ---------

VALIDATION_SCENES: dict[str, dict] = {
    "default": {},
    "dull": {"material": {"ks": 0.05, "m": 4.0}},
    "shiny": {"material": {"ks": 0.8, "m": 100.0}},
    "point": {"lights": [{"type": "point", "position": [1.5, 1.5, 2.0]}], "material": {"ks": 0.3, "m": 30.0}},
    "near point": {
        "lights": [{"type": "point", "position": [0.8, 0.9, 1.3]}],
        "material": {"ks": 0.4, "m": 40.0},
    },
    "blinn, 2 lights": {
        "specular_model": "blinn",
        "material": {"m": 60.0},
        "lights": [
            {"type": "directional", "direction": [0.2, 0.5, 0.8], "color": [0.6, 0.6, 0.6]},
            {"type": "directional", "direction": [-0.8, 0.2, 0.3], "color": [0.5, 0.4, 0.3]},
        ],
    },
    "diffuse, infinite": {"viewer": "infinite", "material": {"ks": 0.0}},
    "camera below": {"camera": {"azimuth": 140.0, "elevation": -35.0}, "material": {"ks": 0.5, "m": 20.0}},
    "back light": {
        "lights": [{"type": "directional", "direction": [0.3, 0.4, -1.0]}],
        "material": {"ks": 0.6, "m": 8.0},
    },
    "m = 1000": {"material": {"ks": 1.0, "m": 1000.0, "kd": 0.3}},
    "8 lights": {
        "lights": [
            {
                "type": "directional",
                "direction": [float(np.cos(a)), 0.4, float(np.sin(a))],
                "color": [0.15] * 3,
            }
            for a in np.linspace(0.0, 6.0, 8)
        ]
    },
}
MIN_ACTUAL = 0.25  # cases whose actual error is below this (levels) say nothing about the ratio


def _uv_sphere(count: int) -> Mesh:
    import trimesh

    s = trimesh.creation.uv_sphere(radius=1.0, count=[count, count])
    return mesh_from_arrays(s.vertices, s.faces, name=f"uv{count}")


def _torus(major: int, minor: int) -> Mesh:
    import trimesh

    t = trimesh.creation.torus(major_radius=1.0, minor_radius=0.4, major_sections=major, minor_sections=minor)
    return mesh_from_arrays(t.vertices, t.faces, name=f"torus{major}x{minor}")


def _wave(cells: int) -> Mesh:
    """y = 0.3 cos(2 pi x) cos(pi z) on [-1, 1]^2 (its extremes lie on the grid for cells % 4 == 0)."""
    x, z = np.meshgrid(np.linspace(-1, 1, cells + 1), np.linspace(-1, 1, cells + 1), indexing="ij")
    v = np.c_[x.ravel(), (0.3 * np.cos(2 * np.pi * x) * np.cos(np.pi * z)).ravel(), z.ravel()]
    i, j = np.meshgrid(np.arange(cells), np.arange(cells), indexing="ij")
    a = (i * (cells + 1) + j).ravel()
    f = np.r_[np.c_[a, a + 1, a + cells + 1], np.c_[a + cells + 1, a + 1, a + cells + 2]]
    return mesh_from_arrays(v, f, name=f"wave{cells}")


def validate(renderer: GLRenderer, size: int) -> dict:
    """Predicted vs actual RMSE (truth: analytic sphere, or the surface tessellated 8x finer)."""
    meshes = [(_uv_sphere(12), None), (_uv_sphere(32), None), (_uv_sphere(64), None)]
    meshes += [(_torus(16, 8), _torus(128, 64)), (_wave(16), _wave(128))]
    cases = []
    for mesh, fine in meshes:
        for name, fields in VALIDATION_SCENES.items():
            scene = Scene.model_validate({**fields, "output": {"width": size, "height": size, "samples": 1}})
            truth = analytic_sphere(scene) if fine is None else render_reference(scene, fine, "phong")
            predicted = predict(scene, mesh).rmse
            for mode in MODES:
                frame = renderer.render(scene, mesh, shading=mode)
                mask = interior_mask(frame.alpha, truth.alpha, truth.depth)
                actual, _ = shading_errors(frame.rgb, truth.rgb, mask)
                row = {"mesh": mesh.name, "scene": name, "mode": mode}
                cases.append({**row, "predicted": round(predicted[mode], 3), "actual": round(actual, 3)})
    counted = [c for c in cases if c["actual"] >= MIN_ACTUAL]
    out: dict = {
        "meshes": [m.name for m, _ in meshes],
        "scenes": list(VALIDATION_SCENES),
        "cases": len(cases),
    }
    out["rule"] = (
        "per mode: max(1.25, 1.1 / min(predicted / actual)) over cases with actual >= 0.25, up to 0.05"
    )
    out["safety"] = {}
    for mode in MODES:
        mine = [c for c in counted if c["mode"] == mode]
        ratios = np.array([c["predicted"] / c["actual"] for c in mine])
        out[mode] = {
            "counted": len(mine),
            "min_ratio": round(float(ratios.min()), 3),
            "median_ratio": round(float(np.median(ratios)), 3),
            "worst": mine[int(np.argmin(ratios))],
        }
        out["safety"][mode] = max(DEFAULT_SAFETY, math.ceil(20 * 1.1 / float(ratios.min())) / 20)
    out["table"] = [[c["mesh"], c["scene"], c["mode"], c["predicted"], c["actual"]] for c in cases]
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--out", default=str(ROOT / "app" / "auto_table.json"))
    parser.add_argument("--no-validate", dest="validate", action="store_false", help="skip the safety factor")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    renderer = GLRenderer()
    meshes = [load_builtin(f"icosphere{level}") for level in LEVELS]
    k = calibrate_k(meshes)
    theta = [float(compute_features(mesh, Normals(), k).theta_geo.mean()) for mesh in meshes]
    print(f"K = {k:.3f}; theta per level: {', '.join(f'{t:.2f}' for t in theta)} deg")

    na = len(LIGHT_ANGLES)
    diffuse = {mode: np.zeros((na, len(meshes))) for mode in MODES}
    specular = {mode: np.zeros((na, len(meshes), len(EXPONENTS))) for mode in MODES}
    for d, angle in enumerate(LIGHT_ANGLES):
        for kind, m, material in materials():
            scene = scene_for(material, light_direction(angle), args.size)
            truth = analytic_sphere(scene)
            for i, mesh in enumerate(meshes):
                for mode in MODES:
                    frame = renderer.render(scene, mesh, shading=mode)
                    rmse, _ = shading_errors(frame.rgb, truth.rgb, interior_mask(frame.alpha, truth.alpha))
                    if kind == "diffuse":
                        diffuse[mode][d, i] = rmse
                    else:
                        specular[mode][d, i, EXPONENTS.index(float(m or 0.0))] = rmse

    size_check = []
    for size in (128, args.size, 512):
        for kind, m, material in materials()[:5:4]:  # diffuse and m = 11
            scene = scene_for(material, light_direction(60.0), size)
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

    def by_theta(values: np.ndarray) -> list:
        """(angle, level, ...) -> per angle, rows by ascending theta, led by theta = 0 (no error)."""
        out = []
        for per_angle in values:
            rows = [np.zeros_like(per_angle[0])] + [per_angle[i] for i in order]
            out.append(np.round(np.asarray(rows, dtype=np.float64), 4).tolist())
        return out

    table = {
        "version": 2,
        "generated_by": "scripts/make_auto_table.py",
        "metric": "RMSE in 8-bit levels (clamp) vs the analytic sphere, inside both silhouettes, 1 px away",
        "size": args.size,
        "samples": 1,
        "camera": CAMERA.model_dump(mode="json"),
        "machine": machine_info(renderer),
        "k_dihedral": round(k, 4),
        "levels": [int(LEVELS[i]) for i in order],
        "light_angle": LIGHT_ANGLES,
        "theta": [0.0] + [round(theta[i], 4) for i in order],
        "m": EXPONENTS,
        "diffuse": {mode: by_theta(diffuse[mode]) for mode in MODES},
        "specular": {mode: by_theta(specular[mode]) for mode in MODES},
        "size_check": size_check,
    }
    if args.validate:
        use_table(table)
        table["validation"] = validate(renderer, args.size)
        table["safety"] = table["validation"]["safety"]
        use_table(None)
        for mode in MODES:
            print(f"validation {mode}: {table['validation'][mode]}; safety {table['safety'][mode]}")
    lines = [f" {json.dumps(key)}: {json.dumps(value)}" for key, value in table.items()]
    Path(args.out).write_text("{\n" + ",\n".join(lines) + "\n}\n")
    print(f"wrote {args.out} in {time.perf_counter() - start:.1f} s")
    print("theta (deg):       ", " ".join(f"{v:6.2f}" for v in table["theta"]))
    for angle_index, angle in enumerate(LIGHT_ANGLES):
        for mode in MODES:
            row = table["diffuse"][mode][angle_index]
            spec = [r[3] for r in table["specular"][mode][angle_index]]
            print(
                f"L-V {angle:5.1f} {mode:8s}",
                " ".join(f"{v:6.2f}" for v in row),
                " | m=11:",
                " ".join(f"{v:6.2f}" for v in spec),
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
