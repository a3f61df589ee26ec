"""The lecture's figures as (mesh, scene) pairs: the golden images of tests/golden/.

Regenerate all of them with ``python scripts/make_golden.py`` (after an intended change only).
"""

from __future__ import annotations

from app.scene import Scene

_OUT = {"width": 192, "height": 192, "samples": 1}
_LIGHT = [{"type": "directional", "direction": [-0.5, 0.6, 0.8]}]


def _scene(**kw) -> Scene:
    # the lecture's plain average of the face normals around a vertex (no crease angle)
    base = {"output": _OUT, "lights": _LIGHT, "camera": {"azimuth": 0.0, "elevation": 0.0},
            "normals": {"crease_angle": None}}
    base.update(kw)
    return Scene.model_validate(base)


def _material(kd: float, ks: float, m: float, ka: float = 0.1) -> dict:
    return {"ka": ka, "kd": kd, "ks": ks, "m": m, "diffuse_color": [0.9, 0.3, 0.2]}


CASES: dict[str, tuple[str, Scene]] = {
    "lambert-sphere": ("icosphere5", _scene(shading="phong", material=_material(0.9, 0.0, 1.0))),
    "phong-kd0.3-ks0.7-m2": ("icosphere5", _scene(shading="phong", material=_material(0.3, 0.7, 2.0))),
    "phong-kd0.7-ks0.3-m0.5": ("icosphere5", _scene(shading="phong", material=_material(0.7, 0.3, 0.5))),
    "coarse-sphere-flat": ("icosphere1", _scene(shading="flat", material=_material(0.7, 0.3, 11.0))),
    "coarse-sphere-gouraud": ("icosphere1", _scene(shading="gouraud", material=_material(0.7, 0.3, 11.0))),
    "teapot-flat": ("teapot", _scene(shading="flat", camera={"azimuth": 30.0, "elevation": 20.0})),
    "teapot-gouraud": ("teapot", _scene(shading="gouraud", camera={"azimuth": 30.0, "elevation": 20.0})),
    "highlight-m1": ("icosphere5", _scene(shading="phong", material=_material(0.5, 0.5, 1.0))),
    "highlight-m3": ("icosphere5", _scene(shading="phong", material=_material(0.5, 0.5, 3.0))),
    "highlight-m11": ("icosphere5", _scene(shading="phong", material=_material(0.5, 0.5, 11.0))),
}
