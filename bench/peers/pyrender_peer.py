"""pyrender (EGL by default; PYOPENGL_PLATFORM=osmesa works too): trimesh loads the STL (vertices
merged, smooth vertex normals), a metallic-roughness material of the same grey, one directional
light, pyrender's fixed 4x MSAA, ``OffscreenRenderer.render`` (draw + RGB readback), Pillow PNG
at compress_level 1 (as Facet)."""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import _common as common  # noqa: E402
import numpy as np  # noqa: E402
import pyrender  # noqa: E402
import trimesh  # noqa: E402
from PIL import Image  # noqa: E402


class Pyrender:
    def __init__(self, size: int):
        self.size = size
        self.renderer = pyrender.OffscreenRenderer(size, size)
        self.scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 1.0], ambient_light=[common.KA] * 3)
        self.material = pyrender.MetallicRoughnessMaterial(
            baseColorFactor=[*common.DIFFUSE, 1.0], metallicFactor=0.0, roughnessFactor=0.5)
        # a light's pose points its -Z axis along the light's travel (towards the surface)
        self.scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=2.0),
                       pose=np.linalg.inv(common.look_at(common.LIGHT_TOWARDS, np.zeros(3),
                                                         np.array([0.0, 1.0, 0.0]))))
        self.mesh_node = None
        self.camera_node = None

    def resize(self, size: int) -> None:
        if size != self.size:
            self.size = size
            self.renderer.viewport_width = self.renderer.viewport_height = size

    def load(self, path: str) -> None:
        tm = trimesh.load(path, file_type="stl")
        if self.mesh_node is not None:
            self.scene.remove_node(self.mesh_node)
            self.scene.remove_node(self.camera_node)
        self.mesh_node = self.scene.add(pyrender.Mesh.from_trimesh(tm, material=self.material, smooth=True))
        cam = common.framing(*common.bounds(tm.vertices))
        camera = pyrender.PerspectiveCamera(yfov=np.radians(cam["fov_y"]), znear=cam["near"],
                                            zfar=cam["far"], aspectRatio=1.0)
        self.camera_node = self.scene.add(
            camera, pose=np.linalg.inv(common.look_at(cam["eye"], cam["target"], cam["up"])))

    def frame(self) -> np.ndarray:
        color, _depth = self.renderer.render(self.scene, flags=pyrender.RenderFlags.SKIP_CULL_FACES)
        return color

    def save(self, out: str) -> None:
        Image.fromarray(self.frame()).save(out, format="PNG", compress_level=1)


if __name__ == "__main__":
    common.run(Pyrender)
