#!/usr/bin/env python3
"""Regenerate the gallery: docs/gallery/<name>.png from the real renderer (app.pipeline.render_png),
docs/gallery/<name>.json (the POST /v1/render body that makes the same picture) and docs/gallery.md.

    .venv/bin/python scripts/make_gallery.py            # everything
    .venv/bin/python scripts/make_gallery.py --md-only  # only docs/gallery.md (no GL needed)

The PNGs are encoded at the service's default compression level, so on the same GL driver
``curl --data-binary @docs/gallery/<name>.json .../v1/render`` returns the very same bytes.
The prose of docs/gallery.md lives here too (GUIDE and QUICK_START below): edit it here.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from gallery_meshes import write_all as write_meshes  # noqa: E402

from app.common.files import write_atomic  # noqa: E402
from app.scene import Scene  # noqa: E402

OUT = ROOT / "docs" / "gallery"
MD = ROOT / "docs" / "gallery.md"
SIZE = {"width": 256, "height": 256}
RED = [0.9, 0.3, 0.2]
FRONT = {"azimuth": 0.0, "elevation": 0.0}
KEY = {"type": "directional", "direction": [-0.5, 0.6, 0.8]}


MESHES = OUT / "meshes"  # files the gallery makes (scripts/make_gallery.py) for the upload shots


@dataclass(frozen=True)
class Shot:
    name: str
    caption: str
    mesh: str  # a built-in name, or a file under docs/gallery/meshes/ (uploaded with its siblings)
    scene: dict[str, Any]
    siblings: tuple[str, ...] = ()  # the files beside the mesh it names (multipart parts)
    beside: str = ""  # another renderer's picture of the same file (docs/gallery/<beside>.png)

    @property
    def upload(self) -> bool:
        return "." in self.mesh

    def request(self) -> dict[str, Any]:
        """The POST /v1/render body (built-ins), or the scene part of the multipart upload."""
        return self.scene if self.upload else {"mesh": self.mesh, "scene": self.scene}

    def curl(self) -> str:
        parts = [f"-F mesh=@docs/gallery/meshes/{self.mesh}"]
        parts += [f"-F {name}=@docs/gallery/meshes/{name}" for name in self.siblings]
        parts.append(f"-F scene=@docs/gallery/{self.name}.json")
        return "curl -sS -o out.png " + " ".join(parts) + " http://127.0.0.1:8000/v1/render"


LECTURE_NORMALS = {"crease_angle": None}  # the lecture's plain average across every edge


def sphere(caption: str, name: str, mesh: str = "icosphere5", **scene: Any) -> Shot:
    base: dict[str, Any] = {"output": SIZE, "camera": FRONT, "lights": [KEY], "normals": LECTURE_NORMALS}
    return Shot(name, caption, mesh, {**base, **scene})


def teapot(caption: str, name: str, **scene: Any) -> Shot:
    base: dict[str, Any] = {"output": SIZE, "camera": NEAR, "normals": LECTURE_NORMALS}
    return Shot(name, caption, "teapot", {**base, **scene})


def material(kd: float, ks: float, m: float, ka: float = 0.1) -> dict[str, Any]:
    return {"ka": ka, "kd": kd, "ks": ks, "m": m, "diffuse_color": RED}


RGB_LIGHTS = [
    {
        "type": "point",
        "position": [-2.5, 1.0, 2.0],
        "color": [1.0, 0.15, 0.1],
        "attenuation": [0.3, 0.0, 0.1],
    },
    {"type": "point", "position": [0.0, 2.8, 1.5], "color": [0.1, 0.9, 0.2], "attenuation": [0.3, 0.0, 0.1]},
    {"type": "point", "position": [2.5, 0.8, 2.0], "color": [0.15, 0.3, 1.0], "attenuation": [0.3, 0.0, 0.1]},
]
WHITE = {"ka": 0.1, "kd": 0.7, "ks": 0.5, "m": 40, "diffuse_color": [0.9, 0.9, 0.9]}
MANY_LIGHTS = [
    {"type": "directional", "direction": [x, y, 1.0], "color": [0.7, 0.7, 0.7]}
    for x in (-1.5, -0.5, 0.5, 1.5)
    for y in (0.9, -0.1)
]
DIM = [0.25, 0.25, 0.25]
NEAR = {"azimuth": 30.0, "elevation": 20.0, "zoom": 1.1}
FOG = [0.12, 0.14, 0.2]
HAZE = [0.72, 0.78, 0.85]
FOGGY = {**SIZE, "background": FOG}
CUE = {"color": FOG, "s_front": 1.0, "s_back": 0.1}
SHEET = {
    "output": FOGGY,
    "camera": {"azimuth": 45.0, "elevation": 30.0, "zoom": 1.2},
    "material": {"diffuse_color": [0.85, 0.75, 0.5], "ks": 0.4, "m": 25},
    "lights": [{"type": "directional", "direction": [0.3, 1.0, 0.6]}],
}

# (heading, text, shots): one table row of pictures each
GUIDE: list[tuple[str, str, list[Shot]]] = [
    (
        "The specular exponent m",
        "The highlight is Ks·Os·Ip·cos^m(α): the larger m, the smaller and sharper the highlight "
        "(the lecture's cos, cos³ and cos¹¹). Kd = Ks = 0.5 on a finely tessellated sphere, Phong shading.",
        [
            sphere(f"m = {m}", f"highlight-m{m}", shading="phong", material=material(0.5, 0.5, m))
            for m in (1, 3, 11)
        ],
    ),
    (
        "Diffuse and specular coefficients",
        "The lecture's three spheres: a Lambertian surface (Ks = 0), then the specular part dominating "
        "(Kd 0.3, Ks 0.7, m 2), then the diffuse part dominating (Kd 0.7, Ks 0.3, m 0.5).",
        [
            sphere("Kd 0.9, Ks 0 (Lambert)", "kd0.9-ks0", shading="phong", material=material(0.9, 0.0, 1.0)),
            sphere(
                "Kd 0.3, Ks 0.7, m 2", "kd0.3-ks0.7-m2", shading="phong", material=material(0.3, 0.7, 2.0)
            ),
            sphere(
                "Kd 0.7, Ks 0.3, m 0.5", "kd0.7-ks0.3-m0.5", shading="phong", material=material(0.7, 0.3, 0.5)
            ),
        ],
    ),
    (
        "Flat, Gouraud and Phong shading on a coarse sphere",
        "An icosphere of 80 triangles. Flat: one intensity per triangle. Gouraud: intensities at the "
        "vertices, interpolated (the highlight smears or vanishes between vertices). Phong: the normal "
        "interpolated and the model evaluated at every pixel.",
        [
            sphere(
                mode.capitalize(),
                f"coarse-sphere-{mode}",
                "icosphere1",
                shading=mode,
                material=material(0.7, 0.3, 11),
            )
            for mode in ("flat", "gouraud", "phong")
        ],
    ),
    (
        "Flat, Gouraud and Phong shading on the teapot",
        "The lecture's teapot: faceted, then the smooth metallic look of interpolated shading.",
        [
            teapot(mode.capitalize(), f"teapot-{mode}", shading=mode, material={"m": 30, "ks": 0.5})
            for mode in ("flat", "gouraud", "phong")
        ],
    ),
    (
        "Several coloured lights",
        "Three attenuated point lights, red, green and blue: where two overlap their colours add "
        "(a white teapot, then a glossy sphere with Phong's (R·V)^m, m = 40, then Blinn's half-vector "
        "(N·H)^m: the angle between N and H is about half that between R and V, so m four times as large "
        "gives about the same highlight).",
        [
            teapot(
                "Red, green and blue point lights",
                "rgb-lights",
                material=WHITE,
                lights=RGB_LIGHTS,
                ambient=DIM,
            ),
            sphere(
                "The same lights on a sphere",
                "rgb-lights-sphere",
                material=WHITE,
                lights=RGB_LIGHTS,
                ambient=DIM,
            ),
            sphere(
                "Blinn (N·H)^m, m = 160",
                "rgb-lights-blinn",
                material={**WHITE, "m": 160},
                lights=RGB_LIGHTS,
                ambient=DIM,
                specular_model="blinn",
            ),
        ],
    ),
    (
        "Intensities over 1: tone mapping",
        "Eight white directional lights add up to well over 1. Clamp cuts every channel at 1 (the "
        "highlights burn out), normalize divides by the image's maximum, log maps "
        "log(1 + k·I/W)/log(1 + k) with W the image's maximum.",
        [
            teapot(f"tone {t}", f"many-lights-{t}", lights=MANY_LIGHTS, camera=NEAR, output={**SIZE, **o})
            for t, o in (
                ("clamp", {"tone": "clamp"}),
                ("normalize", {"tone": "normalize"}),
                ("log", {"tone": "log", "log_white": "max"}),
            )
        ],
    ),
    (
        "Depth cueing",
        "Atmospheric attenuation I' = s·I + (1 − s)·I_dc, s falling linearly from s_front at the near "
        "side of the bounding sphere to s_back at its far side: far parts fade into the fog colour.",
        [
            Shot("depth-cue-off", "Corrugated sheet, no depth cue", "sheet", {**SHEET}),
            Shot("depth-cue-on", "s from 1 to 0.1", "sheet", {**SHEET, "depth_cue": CUE}),
            Shot(
                "depth-cue-haze",
                "Fading into a light haze",
                "sheet",
                {**SHEET, "output": {**SIZE, "background": HAZE}, "depth_cue": {**CUE, "color": HAZE}},
            ),
        ],
    ),
]

STUDIO_VIEW = {"output": SIZE, "preset": "studio"}
CAD = {"output": SIZE, "camera": {"azimuth": 35.0, "elevation": 30.0}, "lights": [KEY], "viewer": "infinite"}
GUIDE += [
    (
        "The lecture's look and the studio look",
        "Left: the lecture's scene (one light, the scene's own view, tone clamp, linear output), the "
        "default. Right: `\"preset\": \"studio\"`, what `facet thumbs` and the playground use: a key, a "
        "fill and a rim light from the isometric view, tone `fit` (the coefficients scaled so that nothing "
        "can clip, whatever the file's material) and sRGB output (files give their colours in sRGB).",
        [
            teapot("The lecture: teapot", "lecture-teapot"),
            Shot("studio-teapot", "Studio: teapot", "teapot", STUDIO_VIEW),
            Shot("studio-bolt", "Studio: a bolt (STL)", "bolt.stl", STUDIO_VIEW),
        ],
    ),
    (
        "Materials from the file",
        "A mesh brings its own materials: an OBJ's MTL (Ka, Kd, Ks, Ns: the lecture's model itself), a "
        "glTF's baseColorFactor per primitive, per-vertex colours of a PLY. Uploads bring the files they "
        "name as further multipart parts (`-F bolt.mtl=@bolt.mtl`); "
        "`\"material\": {\"source\": \"scene\"}` ignores them. See docs/formats.md for each format.",
        [
            Shot("file-bolt-obj", "OBJ + MTL: steel and brass", "bolt.obj", STUDIO_VIEW, ("bolt.mtl",)),
            Shot("file-shapes-gltf", "glTF + .bin: three primitives", "shapes.gltf", STUDIO_VIEW,
                 ("shapes.bin",)),
            Shot("file-colours-ply", "PLY vertex colours", "colours.ply", STUDIO_VIEW),
        ],
    ),
    (
        "Hard edges: a CAD part",
        "A bolt from a CAD tool (an STL: no normals in the file), one light, an infinite viewer. With the "
        "lecture's plain average across every edge (`crease_angle: null`) its flat faces are pillowed, with "
        "dark streaks. The default crease angle, 43° (measured on CAD and organic meshes: "
        "docs/crease-angle.md), keeps the head's faces flat and its edges hard, while the 32 facets of the "
        "round shank (11.25° apart) stay smooth.",
        [
            Shot("cad-bolt-average", "crease_angle null (the lecture's average)", "bolt.stl",
                 {**CAD, "normals": LECTURE_NORMALS}),
            Shot("cad-bolt-crease", "the default: crease_angle 43", "bolt.stl", CAD),
            Shot("cad-bolt-flat", "flat shading, for comparison", "bolt.stl", {**CAD, "shading": "flat"}),
        ],
    ),
    (
        "CAD files: STEP and IGES, beside f3d",
        "STEP and IGES files tessellated by OpenCascade (the `facet[cad]` extra: docs/formats.md), with "
        "the colours their faces, parts and instances carry and the normals OpenCascade computes (hard "
        "edges between B-rep faces, no crease angle). Top row: Facet's studio look. Bottom row: f3d 4.0 "
        "(its Python module, offscreen on the same Mesa llvmpipe, default options, grid and axes off, +Z "
        "up, the camera turned like the studio's) on the same files: with its default `model.coloring` "
        "(material) the wheel draws them without their colours (`direct` colours the block only). "
        "`featuretype.STEP` and `base_interface_AP214.STEP` are trimesh's public test models (MIT licence, "
        "copied into docs/gallery/meshes/); `bench.step` and `bench.igs` are tests/mesh/data's (a red "
        "block with a blue top face, a green peg instance, a plate inheriting its tray's yellow; IGES "
        "keeps no assembly, and OpenCascade's IGES writer put the peg's green on its caps only).",
        [
            Shot("step-featuretype", "featuretype.STEP", "featuretype.STEP", STUDIO_VIEW,
                 beside="f3d-featuretype"),
            Shot("step-base-interface", "base_interface_AP214.STEP", "base_interface_AP214.STEP", STUDIO_VIEW,
                 beside="f3d-base-interface"),
            Shot("step-bench", "bench.step", "bench.step", STUDIO_VIEW, beside="f3d-bench"),
            Shot("iges-bench", "bench.igs", "bench.igs", STUDIO_VIEW, beside="f3d-bench-iges"),
        ],
    ),
]

QUICK_START = """\
## Quick start

Start the service (it binds 127.0.0.1; the playground is at http://127.0.0.1:8000/):

```sh
make serve                       # or: .venv/bin/facet serve --port 8000
```

### curl

```sh
# a built-in mesh, JSON body: any request of this gallery works as it is
curl -sS -o m11.png -H 'Content-Type: application/json' \\
  --data-binary @docs/gallery/highlight-m11.json http://127.0.0.1:8000/v1/render

# your own mesh file (STL/OBJ/PLY/OFF/GLB/glTF) and a scene, multipart
curl -sS -o part.png -F mesh=@part.stl \\
  --form-string 'scene={"material": {"m": 30, "diffuse_color": [0.9, 0.3, 0.2]}, "shading": "gouraud"}' \\
  http://127.0.0.1:8000/v1/render

# the cacheable GET form (built-ins): flattened parameters, repeatable lights
curl -sS -o teapot.png \\
  'http://127.0.0.1:8000/v1/render/teapot?m=30&shading=flat&light=dir:1,1,1:1,0.3,0.3'
```

Errors are JSON naming the field at fault: `{"status": 422, "message": "scene.material.m: Input should be
less than or equal to 1000000000", "field": "scene.material.m", "request_id": "..."}`.

### Python (httpx)

```python
import json
import httpx

with httpx.Client(base_url="http://127.0.0.1:8000", timeout=60) as client:
    reply = client.post("/v1/render", json={"mesh": "teapot", "scene": {"material": {"m": 30}}})
    reply.raise_for_status()
    open("teapot.png", "wb").write(reply.content)
    print(reply.headers["X-Render-Time"], reply.headers["X-Shading"], reply.headers["X-Variant"])

    with open("part.stl", "rb") as mesh:
        reply = client.post(
            "/v1/render",
            files={"mesh": ("part.stl", mesh)},
            data={"scene": json.dumps({"shading": "phong", "output": {"width": 512, "height": 512}})},
        )
    reply.raise_for_status()
    open("part.png", "wb").write(reply.content)
```

### The command line

```sh
facet meshes                                            # the built-ins
facet render teapot -o teapot.png --m 30 --shading gouraud --light dir:1,1,1:1,0.3,0.3
facet render part.stl -o part.png --size 512 --ka 0.1 --kd 0.6 --ks 0.4 --m 50
echo '{"depth_cue": {"color": [0, 0, 0], "s_back": 0.2}}' > fog.json
facet render teapot -o fog.png --scene fog.json --azimuth 75
```
"""


def readme_section(shots: list[tuple[str, Shot]]) -> str:
    cells = " | ".join(
        f'<a href="docs/gallery.md"><img src="docs/gallery/{s.name}.png" width="150" alt="{label}"></a>'
        for label, s in shots
    )
    captions = " | ".join(label for label, _ in shots)
    return f"""\
## README section

The text below is meant for README.md (the paths are relative to the repository root).

````markdown
## Gallery

Every picture below was made by the real renderer from a request you can send yourself:
[docs/gallery.md](docs/gallery.md) shows each with its request, regenerated by
`.venv/bin/python scripts/make_gallery.py`. Try it live in the playground at `/` of `make serve`.

| {captions} |
|{"---|" * len(shots)}
| {cells} |

![The playground](docs/img/playground.png)

```sh
make serve   # then, in another terminal:
curl -sS -o m11.png -H 'Content-Type: application/json' \\
  --data-binary @docs/gallery/highlight-m11.json http://127.0.0.1:8000/v1/render
```

```python
import httpx
request = {{"mesh": "teapot", "scene": {{"material": {{"m": 30}}, "shading": "gouraud"}}}}
reply = httpx.post("http://127.0.0.1:8000/v1/render", json=request, timeout=60)
open("teapot.png", "wb").write(reply.content)
```

```sh
facet render teapot -o teapot.png --m 30 --shading gouraud
```

More: [docs/gallery.md](docs/gallery.md) (curl, httpx and CLI quick start, every figure's request).
````
"""


def request_text(shot: Shot) -> str:
    """Indented JSON with short lists of numbers kept on one line."""
    text = json.dumps(shot.request(), indent=2, ensure_ascii=False)
    flat = re.sub(r"\[\s+([-0-9.e, \n]+?)\s+\]", lambda m: "[" + re.sub(r",\s+", ", ", m[1]) + "]", text)
    return flat + "\n"


def markdown() -> str:
    parts = [
        "# Gallery",
        "",
        "Made by `scripts/make_gallery.py` from the real renderer (`app.pipeline.render_png`); every picture "
        "comes with the request that made it (`docs/gallery/<name>.json`, a `POST /v1/render` body). "
        "Regenerate everything with `.venv/bin/python scripts/make_gallery.py` (this page included: edit "
        "its text in the script).",
        "",
        "![The playground](img/playground.png)",
        "",
        "The playground (`/` of a running `facet serve`): the studio and lecture looks, every parameter, "
        "lights, orbit by dragging, uploads with their files (an OBJ's MTL, a glTF's .bin) and their "
        "parts in their own colours, the flat/Gouraud/Phong comparison and copy as curl.",
        "",
    ]
    for heading, text, shots in GUIDE:
        parts += [f"## {heading}", "", text, ""]
        parts.append("| " + " | ".join(s.caption for s in shots) + " |")
        parts.append("|" + "---|" * len(shots))
        parts.append("| " + " | ".join(f"![{s.caption}](gallery/{s.name}.png)" for s in shots) + " |")
        if any(s.beside for s in shots):
            row = " | ".join(f"![f3d: {s.caption}](gallery/{s.beside}.png)" for s in shots)
            parts.append(f"| {row} |")
        parts.append("")
        for s in shots:
            how = [] if not s.upload else ["```sh", s.curl(), "```", ""]
            parts += [
                f"<details><summary>{s.caption}: <code>gallery/{s.name}.json</code></summary>",
                "",
                *how,
                "```json",
                request_text(s).rstrip(),
                "```",
                "",
                "</details>",
                "",
            ]
    parts.append(QUICK_START)
    labels = ["m = 11", "flat, 80 triangles", "Phong, 80 triangles", "coloured lights", "depth cue"]
    shots = [GUIDE[0][2][2], GUIDE[2][2][0], GUIDE[2][2][2], GUIDE[4][2][0], GUIDE[6][2][1]]
    highlights = list(zip(labels, shots, strict=True))
    parts.append(readme_section(highlights))
    return "\n".join(parts)


def render_all() -> None:
    from app.gpu import GLRenderer
    from app.mesh import load_builtin, load_mesh
    from app.pipeline import render_png

    renderer = GLRenderer()
    print(f"renderer: {renderer.info()['renderer']}")
    OUT.mkdir(parents=True, exist_ok=True)
    write_meshes(MESHES)
    try:
        for _, _, shots in GUIDE:
            for shot in shots:
                scene = Scene.model_validate(shot.scene)
                mesh = load_mesh(MESHES / shot.mesh) if shot.upload else load_builtin(shot.mesh)
                result = render_png(renderer, scene, mesh)
                write_atomic(OUT / f"{shot.name}.png", result.png)
                write_atomic(OUT / f"{shot.name}.json", request_text(shot).encode())
                print(
                    f"{shot.name:22s} {shot.mesh:10s} {result.variant:32s} {len(result.png) // 1024:4d} KiB"
                )
    finally:
        renderer.release()


def f3d_picture(mesh: Path, out: Path, size: int = 256) -> None:
    """f3d's picture of ``mesh`` (its Python module, offscreen, default options but no grid or axes,
    +Z up, the camera turned 35 degrees about the up axis and raised 30 degrees from f3d's default)."""
    import f3d

    f3d.Engine.autoload_plugins()
    engine = f3d.Engine.create(True)
    engine.options.update({"render.grid.enable": False, "ui.axis": False, "scene.up_direction": "+Z"})
    engine.window.size = (size, size)
    engine.scene.add(str(mesh))
    camera = engine.window.camera  # near the studio's isometric view, CAD's +Z up
    camera.reset_to_bounds()
    camera.azimuth(35.0)
    camera.elevation(30.0)
    camera.reset_to_bounds()
    engine.window.render_to_image().save(str(out))


def f3d_pictures() -> None:
    """The ``beside`` pictures, each in a process of its own (f3d's GL context apart from Facet's);
    skipped without the f3d package (``pip install f3d``)."""
    import importlib.util
    import subprocess

    if importlib.util.find_spec("f3d") is None:
        print("f3d is not installed: its pictures are kept as they are")
        return
    for _, _, shots in GUIDE:
        for shot in (s for s in shots if s.beside):
            out = OUT / f"{shot.beside}.png"
            command = [sys.executable, __file__, "--f3d", str(MESHES / shot.mesh), str(out)]
            subprocess.run(command, check=True, capture_output=True)
            print(f"{shot.beside:22s} f3d")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--md-only", action="store_true", help="only rewrite docs/gallery.md")
    parser.add_argument("--f3d", nargs=2, metavar=("MESH", "PNG"), help="f3d's picture of one file")
    args = parser.parse_args(argv)
    if args.f3d:
        f3d_picture(Path(args.f3d[0]), Path(args.f3d[1]))
        return 0
    names = [s.name for _, _, shots in GUIDE for s in shots]
    if len(set(names)) != len(names):
        raise SystemExit("make_gallery: duplicate picture names")
    for _, _, shots in GUIDE:
        for shot in shots:
            Scene.model_validate(shot.scene)  # fail before rendering anything
    if not args.md_only:
        render_all()
        f3d_pictures()
    write_atomic(MD, markdown().encode())
    print(f"wrote {MD.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
