"""The floor: Facet's work with nothing but moderngl, numpy and Pillow, stage by stage.

Same picture as Facet's default thumbnail: binary STL -> merged vertices with mean vertex
normals -> per-pixel Phong (one directional light, local viewer, Ka/Kd/Ks/m of Facet's default
material) at 4x MSAA -> RGB8 read back -> PNG (Pillow, compress_level 1). What it leaves out is
what the floor need not do: validation, float framebuffers and tone mapping, caches.

    python bench/floor.py [--validate] warm|thumb|batch ...   the peer protocol (bench/peers/_common.py)
    python bench/floor.py stages --mesh F --sizes 256,1024 [--repeat N] [--facet]

``stages`` times parse, prepare (merge + normals), upload, draw + finish, readback and encode
(median of N after one untimed pass; context creation and shader compile once), and with
``--facet`` runs Facet's stages on the same files in a separate process (bench/peers/facet_peer.py)
and prints both side by side.

``--validate`` makes it the validating floor (DESIGN §6): before each file is drawn, its scene
(JSON, ``--scene F`` or the document ``facet render --size N`` builds) is parsed into
bench/floor_scene.py's pydantic model, the size of Facet's scene, and the picture's size,
material and light are taken from the validated model. A scene that does not validate stops the
floor with pydantic's message (exit status 2). The validating floor is
bench/floor_validate.py, imported only with ``--validate``.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import moderngl
import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent / "peers"))
import _common as common  # noqa: E402

VERTEX = """
#version 330
uniform mat4 u_mvp;
in vec3 in_position;
in vec3 in_normal;
out vec3 v_position;
out vec3 v_normal;
void main() {
    v_position = in_position;
    v_normal = in_normal;
    gl_Position = u_mvp * vec4(in_position, 1.0);
}
"""
FRAGMENT = """
#version 330
uniform vec3 u_light;
uniform vec3 u_eye;
uniform vec3 u_ambient;
uniform vec3 u_diffuse;
uniform float u_ks;
uniform float u_m;
in vec3 v_position;
in vec3 v_normal;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    vec3 v = normalize(u_eye - v_position);
    if (!gl_FrontFacing) n = -n;
    float nl = dot(n, u_light);
    vec3 color = u_ambient;
    if (nl > 0.0) {
        vec3 r = 2.0 * nl * n - u_light;
        color += u_diffuse * nl + u_ks * pow(max(dot(r, v), 0.0), u_m);
    }
    f_color = vec4(min(color, 1.0), 1.0);
}
"""


def merge(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3, 3) float32 corners -> unique positions (V, 3) and faces (F, 3) (exact duplicates)."""
    flat = np.ascontiguousarray(corners.reshape(-1, 3))
    keys = flat.view(np.dtype((np.void, 12))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return flat[first], inverse.reshape(-1, 3).astype(np.uint32)


def vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """The mean of the unit normals of the faces around each vertex (Facet's default)."""
    p = v.astype(np.float64)
    n = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    acc = np.stack([np.bincount(f.ravel(), np.repeat(n[:, k], 3), len(v)) for k in range(3)], axis=1)
    return (acc / np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-300)).astype(np.float32)


class Floor:
    material = (common.KA, common.KD, common.KS, common.SHININESS, common.DIFFUSE)
    light = tuple(common.LIGHT_TOWARDS)

    def __init__(self, size: int):
        self.ctx = moderngl.create_standalone_context(
            require=330, backend="egl", libegl="libEGL.so.1", libgl="libGL.so.1"
        )
        self.program = self.ctx.program(vertex_shader=VERTEX, fragment_shader=FRAGMENT)
        self.vao = None
        self.buffers: list = []
        self.size = 0
        self.resize(size)

    def resize(self, size: int) -> None:
        if size == self.size:
            return
        self.size = size
        s = (size, size)
        self.fbo = self.ctx.framebuffer(
            [self.ctx.renderbuffer(s, 4, samples=common.SAMPLES)],
            self.ctx.depth_renderbuffer(s, samples=common.SAMPLES),
        )
        self.resolved = self.ctx.framebuffer([self.ctx.renderbuffer(s, 4)])
        self.pixels = bytearray(size * size * 3)

    # the stages
    def parse(self, path: str) -> np.ndarray:
        return common.read_stl(path)

    def prepare(self, corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        v, f = merge(corners)
        return v, vertex_normals(v, f), f

    def upload(self, v: np.ndarray, n: np.ndarray, f: np.ndarray) -> None:
        for buffer in self.buffers:
            buffer.release()
        if self.vao is not None:
            self.vao.release()
        vbo = self.ctx.buffer(np.hstack([v, n]).astype(np.float32).tobytes())
        ibo = self.ctx.buffer(f.tobytes())
        self.buffers = [vbo, ibo]
        self.vao = self.ctx.vertex_array(self.program, [(vbo, "3f 3f", "in_position", "in_normal")],
                                         index_buffer=ibo, index_element_size=4)
        self.count = f.size
        center, radius = common.bounds(v)
        cam = common.framing(center, radius)
        mvp = common.perspective(cam["fov_y"], 1.0, cam["near"], cam["far"]) @ common.look_at(
            cam["eye"], cam["target"], cam["up"])
        self.program["u_mvp"].write(mvp.T.astype("f4").tobytes())
        ka, kd, ks, shininess, diffuse = self.material
        self.program["u_light"].value = self.light
        self.program["u_eye"].value = tuple(cam["eye"])
        self.program["u_ambient"].value = tuple(ka * c for c in diffuse)
        self.program["u_diffuse"].value = tuple(kd * c for c in diffuse)
        self.program["u_ks"].value = ks
        self.program["u_m"].value = shininess

    def draw(self) -> None:
        self.fbo.use()
        self.ctx.viewport = (0, 0, self.size, self.size)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.fbo.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
        assert self.vao is not None
        self.vao.render(moderngl.TRIANGLES, vertices=self.count)
        self.ctx.copy_framebuffer(self.resolved, self.fbo)
        self.ctx.finish()

    def readback(self) -> np.ndarray:
        self.resolved.read_into(self.pixels, components=3)
        return np.frombuffer(self.pixels, np.uint8).reshape(self.size, self.size, 3)[::-1]

    def encode(self, image: np.ndarray) -> bytes:
        out = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(image), "RGB").save(out, format="PNG", compress_level=1)
        return out.getvalue()

    # the peer protocol
    def load(self, path: str) -> None:
        self.upload(*self.prepare(self.parse(path)))

    def frame(self) -> np.ndarray:
        self.draw()
        return self.readback()

    def save(self, out: str) -> None:
        Path(out).write_bytes(self.encode(self.frame()))


STAGES = ("parse", "prepare", "upload", "draw", "readback", "encode")


def stages(meshes: list[str], sizes: list[int], repeat: int) -> dict:
    t0 = time.perf_counter()
    floor = Floor(sizes[0])
    once = {"context_and_compile_ms": (time.perf_counter() - t0) * 1e3}
    rows = []
    for mesh in meshes:
        for size in sizes:
            floor.resize(size)
            samples: dict[str, list[float]] = {s: [] for s in STAGES}
            for i in range(repeat + 1):
                t = [time.perf_counter()]
                corners = floor.parse(mesh)
                t.append(time.perf_counter())
                prepared = floor.prepare(corners)
                t.append(time.perf_counter())
                floor.upload(*prepared)
                t.append(time.perf_counter())
                floor.draw()
                t.append(time.perf_counter())
                image = floor.readback()
                t.append(time.perf_counter())
                floor.encode(image)
                t.append(time.perf_counter())
                if i:  # the first pass is untimed (first-use costs)
                    for k, name in enumerate(STAGES):
                        samples[name].append(t[k + 1] - t[k])
            row = {"mesh": Path(mesh).stem, "size": size, "repeat": repeat}
            row.update({f"{n}_ms": statistics.median(v) * 1e3 for n, v in samples.items()})
            rows.append(row)
    return {"once": once, "stages": rows}


def compare(meshes: list[str], sizes: list[int], repeat: int, facet_python: str, timeout: float) -> dict:
    """The floor's stages in this process, Facet's in a child process (its own venv)."""
    floor = stages(meshes, sizes, repeat)
    script = Path(__file__).resolve().parent / "peers" / "facet_peer.py"
    cmd = [facet_python, str(script), "stages", "--sizes", ",".join(map(str, sizes)),
           "--frames", str(repeat), *[a for m in meshes for a in ("--mesh", m)]]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    line = [x for x in proc.stdout.splitlines() if x.startswith(common.RESULT_MARK)]
    if proc.returncode != 0 or not line:
        return {"floor": floor, "facet": None, "facet_error": proc.stderr[-2000:]}
    return {"floor": floor, "facet": json.loads(line[-1][len(common.RESULT_MARK):])}


STAGE_COLUMNS = ("load", "draw", "readback", "encode", "total")


def _pair(mine: float, theirs: float | None) -> str:
    return f"{mine:9.2f} / " + (f"{theirs:9.2f}" if theirs is not None else "        -")


def stage_table(result: dict) -> str:
    """Floor vs Facet per stage (ms). load = file -> buffers on the GPU: the floor's parse +
    merge/normals + upload, Facet's load_mesh (parse, validate, merge, hash) + upload (normals,
    buffers, program lookup); readback is the read itself (Facet unpremultiplies after it)."""
    facet = {(r["mesh"], r["size"]): r for r in (result.get("facet") or {}).get("stages", [])}
    lines = [f"{'mesh':12s} {'size':>5s} " + " ".join(f"{s:>22s}" for s in STAGE_COLUMNS),
             " " * 19 + " ".join(f"{'floor / facet':>22s}" for _ in STAGE_COLUMNS)]
    for row in result["floor"]["stages"]:
        other = facet.get((row["mesh"], row["size"]), {})
        mine = {"load": row["parse_ms"] + row["prepare_ms"] + row["upload_ms"], "draw": row["draw_ms"],
                "readback": row["readback_ms"], "encode": row["encode_ms"]}
        mine["total"] = sum(mine.values())
        theirs = {"load": other["parse_ms"] + other["upload_ms"] if other else None,
                  "draw": other.get("draw_ms"), "readback": other.get("readback_ms"),
                  "encode": other.get("encode_ms"), "total": other.get("total_ms")}
        cells = [_pair(mine[c], theirs[c]) for c in STAGE_COLUMNS]
        lines.append(f"{row['mesh']:12s} {row['size']:5d} " + " ".join(f"{c:>22s}" for c in cells))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] != "stages":
        if "--validate" in argv:  # imported here: the plain floor must not pay for pydantic
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            import floor_validate

            sys.exit(floor_validate.main(argv))
        common.run(Floor, argv)
        return
    p = argparse.ArgumentParser(prog="floor.py stages")
    p.add_argument("--mesh", action="append", required=True)
    p.add_argument("--sizes", default="256,1024")
    p.add_argument("--repeat", type=int, default=10)
    p.add_argument("--facet", action="store_true", help="Facet's stages too, side by side")
    p.add_argument("--facet-python", default=os.environ.get("FACET_PYTHON", sys.executable))
    p.add_argument("--json", help="write the result here")
    args = p.parse_args(argv[1:])
    sizes = [int(s) for s in args.sizes.split(",")]
    if args.facet:
        result = compare(args.mesh, sizes, args.repeat, args.facet_python, timeout=600)
        print(stage_table(result))
    else:
        result = stages(args.mesh, sizes, args.repeat)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))
    sys.stdout.write(common.RESULT_MARK + json.dumps(result) + "\n")


if __name__ == "__main__":
    main()
