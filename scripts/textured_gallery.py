"""The gallery's textured section (issue 20): trimesh's public textured models as ``facet thumbs``
draws them (the studio preset, 256²) beside f3d's picture of the same file, where f3d is installed
(``pip install f3d``: its Python module renders offscreen through EGL on Mesa here).

The models are not in this repository (CI has none), so the pictures are made from a folder given
on the command line and committed under docs/gallery/textured/; the section's text is written
whether or not they are regenerated:

    .venv/bin/python scripts/make_gallery.py --models /path/to/trimesh/models
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "gallery" / "textured"
SIDE = 256


@dataclass(frozen=True)
class Model:
    file: str  # under the models folder; its textures beside it
    caption: str

    @property
    def stem(self) -> str:
        return Path(self.file).name.replace(" ", "-").replace(".", "-")


MODELS = (
    Model("Duck.glb", "Duck.glb (one 512² PNG in the GLB)"),
    Model("CesiumMilkTruck.glb", "CesiumMilkTruck.glb (4 parts, a 2048² PNG)"),
    Model("BoxTextured.glb", "BoxTextured.glb"),
    Model("fuze.obj", "fuze.obj + fuze.obj.mtl + 'fuze uv.jpg' (MeshLab's Ns 0, Ks 1: no highlight)"),
    Model("fuze.ply", "fuze.ply (comment TextureFile, per-corner texcoord; f3d 4.0 reads no texture)"),
)


def render_facet(models: Path) -> None:
    """Each model through the real renderer with the studio preset, as ``facet thumbs`` draws it."""
    from app.common.files import write_atomic
    from app.gpu import GLRenderer
    from app.mesh import load_mesh
    from app.pipeline import render_png
    from app.scene import Scene

    scene = Scene.model_validate({"preset": "studio", "output": {"width": SIDE, "height": SIDE}})
    renderer = GLRenderer()
    try:
        for model in MODELS:
            result = render_png(renderer, scene, load_mesh(models / model.file))
            write_atomic(OUT / f"{model.stem}-facet.png", result.png)
            print(f"{model.file:24s} facet {result.variant}")
    finally:
        renderer.release()


def render_f3d(models: Path) -> bool:
    """Each model by f3d's offscreen EGL engine at its default look, turned to Facet's iso view
    (False where f3d is not installed)."""
    try:
        import f3d
    except ImportError:
        print("f3d is not installed: its pictures are kept as they are")
        return False
    f3d.Engine.autoload_plugins()
    for model in MODELS:
        engine = f3d.Engine.create_egl()
        engine.window.size = SIDE, SIDE
        engine.scene.add(str(models / model.file))
        camera = engine.window.camera
        camera.azimuth(45.0)
        camera.elevation(35.26)
        camera.reset_to_bounds()
        engine.window.render_to_image().save(str(OUT / f"{model.stem}-f3d.png"))
        print(f"{model.file:24s} f3d {f3d.__version__}")
    return True


def render(models: Path) -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    render_facet(models)
    render_f3d(models)


def section() -> list[str]:
    """The markdown of the section (the pictures as committed)."""
    lines = [
        "## Textured files beside f3d",
        "",
        "trimesh's public textured models (its `models/` folder) as `facet thumbs` draws them (the studio "
        "preset, 256², base-colour textures as Od, sRGB decoded before filtering) and as f3d 4.0 draws them "
        "(its offscreen EGL engine on the same Mesa llvmpipe, its default look: PBR, a grey background, "
        "turned to the same iso view and framed by its own rule). Regenerate with "
        "`.venv/bin/python scripts/make_gallery.py --models DIR` (DIR: trimesh's models folder; "
        "scripts/textured_gallery.py).",
        "",
        "| file | Facet | f3d |",
        "|---|---|---|",
    ]
    for model in MODELS:
        lines.append(f"| {model.caption} | ![{model.file} by Facet](gallery/textured/{model.stem}-facet.png) "
                     f"| ![{model.file} by f3d](gallery/textured/{model.stem}-f3d.png) |")
    return lines + [""]
