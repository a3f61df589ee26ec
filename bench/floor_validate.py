"""The validating floor: bench/floor.py's floor that parses its scene into a pydantic model of the
size of Facet's (bench/floor_scene.py) before each file it draws (``bench/floor.py --validate``).

    python bench/floor.py --validate [--scene F] warm|thumb|batch ...

Without ``--scene`` the scene is the JSON document ``facet render --size N --azimuth 45
--elevation 35.26`` builds; the picture's size, material and light are taken from the validated
model, so the validation is on the path of every picture. A scene that does not validate stops
it with pydantic's message naming the field (exit status 2).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pydantic

sys.path.insert(0, str(Path(__file__).resolve().parent / "peers"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common as common  # noqa: E402
import floor  # noqa: E402
import floor_scene  # noqa: E402


class ValidatingFloor(floor.Floor):
    """One ``FloorScene.model_validate_json`` per file loaded, its values drawn."""

    scene_text: str | None = None  # --scene F's text; None: the document for the requested size

    def __init__(self, size: int):
        self.requested = size
        super().__init__(size)

    def load(self, path: str) -> None:
        text = self.scene_text or json.dumps(floor_scene.scene_for(self.requested))
        scene = floor_scene.FloorScene.model_validate_json(text)
        m, light = scene.material, scene.lights[0]
        self.material = (m.ka, m.kd, m.ks, m.m, m.diffuse_color)
        direction = np.asarray(getattr(light, "direction", common.LIGHT_TOWARDS), float)
        self.light = tuple(direction / np.linalg.norm(direction))
        self.resize(scene.output.width)
        super().load(path)


def without_flags(argv: list[str]) -> list[str]:
    """The peer protocol's arguments, ``--validate`` and ``--scene F`` taken out (the scene's
    text kept on the class)."""
    rest = [a for a in argv if a != "--validate"]
    if "--scene" in rest:
        k = rest.index("--scene")
        ValidatingFloor.scene_text = Path(rest[k + 1]).read_text()
        rest = rest[:k] + rest[k + 2:]
    return rest


def main(argv: list[str]) -> int:
    try:
        common.run(ValidatingFloor, without_flags(argv))
    except pydantic.ValidationError as error:
        print(f"floor.py --validate: the scene does not validate: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main(["--validate", *sys.argv[1:]]))
