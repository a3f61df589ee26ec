"""f3d (the pip package's Python bindings, offscreen EGL engine): f3d's own STL reader, one
scene light (f3d's default lights removed), the camera set from the file's bounds (read with
numpy: f3d does not report them), FXAA (f3d offers no MSAA: fxaa/ssaa/taa; FXAA is the cheapest,
so this favours f3d), ``render_to_image`` (draw + readback), ``Image.save`` for the PNG."""

from __future__ import annotations

import _common as common
import f3d
import numpy as np


class F3d:
    def __init__(self, size: int):
        try:
            f3d.Log.set_verbose_level(f3d.Log.QUIET)
        except AttributeError:
            pass
        try:
            self.engine = f3d.Engine.create_egl()
        except Exception:  # no EGL: whatever offscreen window this build has
            self.engine = f3d.Engine.create(True)
        options = self.engine.options
        options["render.effect.antialiasing.mode"] = "fxaa"
        options["render.background.color"] = [0.0, 0.0, 0.0]
        self.window = self.engine.window
        self.size = 0
        self.resize(size)

    def resize(self, size: int) -> None:
        if size != self.size:
            self.size = size
            self.window.size = (size, size)

    def load(self, path: str) -> None:
        scene = self.engine.scene
        scene.clear()
        scene.add(path)
        scene.remove_all_lights()
        scene.add_light(f3d.LightState(type=f3d.LightType.SCENE_LIGHT,
                                       direction=tuple(-common.LIGHT_TOWARDS), positional_light=False))
        cam = common.framing(*common.bounds(common.read_stl(path)))
        camera = self.window.camera
        camera.position = tuple(cam["eye"])
        camera.focal_point = tuple(cam["target"])
        camera.view_up = tuple(cam["up"])
        camera.view_angle = cam["fov_y"]

    def frame(self) -> np.ndarray:
        return np.frombuffer(self.window.render_to_image().content, np.uint8)

    def save(self, out: str) -> None:
        self.window.render_to_image().save(out)


if __name__ == "__main__":
    common.run(F3d)
