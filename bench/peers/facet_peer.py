"""Facet through its Python API, in Facet's own venv (the runner uses the ``facet`` CLI for the
cold and batch measurements; this script does the warm frames and the per-stage timings).

Warm frame = ``pipeline.draw``: what the service and the batch workers call per
thumbnail before PNG encoding. For the default output (clamp, 8 bits) that is draw, MSAA resolve,
tone map and quantisation on the GPU and the read back of the RGB bytes (``GLRenderer.render_8bit``);
other outputs read back the float image (``GLRenderer.render``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import _common as common
import numpy as np

from app import pipeline
from app.gpu import Frame8, GLRenderer
from app.mesh import Mesh, load_mesh, mesh_from_arrays
from app.scene import Camera, Output, Scene


def scene_for(size: int) -> Scene:
    return Scene(camera=Camera(azimuth=common.AZIMUTH, elevation=common.ELEVATION),
                 output=Output(width=size, height=size, samples=common.SAMPLES))


class Facet:
    def __init__(self, size: int):
        self.renderer = GLRenderer()
        self.scene = scene_for(size)
        self.mesh: Mesh | None = None
        self.timings: list[dict[str, float]] = []

    def resize(self, size: int) -> None:
        self.scene = scene_for(size)

    def load(self, path: str) -> None:
        self.mesh = load_mesh(path)

    def frame(self) -> np.ndarray:
        assert self.mesh is not None
        frame = pipeline.draw(self.renderer, self.scene, self.mesh).frame
        self.timings.append(frame.timings)
        return frame.rgb8 if isinstance(frame, Frame8) else frame.rgb

    def save(self, out: str) -> None:
        assert self.mesh is not None
        Path(out).write_bytes(pipeline.render_png(self.renderer, self.scene, self.mesh).png)

    @property
    def extra(self) -> dict[str, float]:
        """Medians of Facet's own stage timings over the frames since the last call."""
        taken, self.timings = self.timings, []
        return {f"{k}_ms": statistics.median(t[k] for t in taken) * 1e3 for k in (taken[0] if taken else {})}


def stages(meshes: list[str], sizes: list[int], repeat: int) -> dict:
    """Facet's stages: parse (load_mesh), upload (normals + buffers, a cache miss each time),
    draw, readback (Frame.timings: for the default output tone map + quantise on the GPU and the
    read back of the bytes), encode (PNG, and a host tone map for other outputs, as render_png)."""
    t0 = time.perf_counter()
    renderer = GLRenderer(mesh_cache_bytes=0)  # keeps one mesh: alternating two forces an upload
    once = {"context_ms": (time.perf_counter() - t0) * 1e3}
    rows = []
    for path in meshes:
        for size in sizes:
            scene = scene_for(size)
            samples: dict[str, list[float]] = {k: [] for k in ("parse", "setup", "upload", "draw",
                                                               "readback", "encode")}
            for i in range(repeat + 1):
                t = time.perf_counter()
                mesh = load_mesh(path)
                parse = time.perf_counter() - t
                if i % 2:  # the same geometry under another content hash: a cache miss
                    mesh = mesh_from_arrays(mesh.vertices, mesh.faces, name="copy")
                drawn = pipeline.draw(renderer, scene, mesh)
                frame = drawn.frame
                t = time.perf_counter()
                pipeline.finish(drawn)
                encode = time.perf_counter() - t
                if i:
                    samples["parse"].append(parse)
                    samples["encode"].append(encode)
                    for k in ("setup", "upload", "draw", "readback"):
                        samples[k].append(frame.timings[k])
            row = {"mesh": Path(path).stem, "size": size, "repeat": repeat}
            row.update({f"{k}_ms": statistics.median(v) * 1e3 for k, v in samples.items()})
            row["upload_ms"] += row.pop("setup_ms")  # program lookup and uniforms: part of the upload
            row["total_ms"] = sum(row[f"{k}_ms"] for k in ("parse", "upload", "draw", "readback", "encode"))
            rows.append(row)
    return {"once": once, "stages": rows}


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] != "stages":
        common.run(Facet, argv)
        return
    p = argparse.ArgumentParser(prog="facet_peer.py stages")
    p.add_argument("--mesh", action="append", required=True)
    p.add_argument("--sizes", default="256,1024")
    p.add_argument("--frames", type=int, default=10)
    args = p.parse_args(argv[1:])
    result = stages(args.mesh, [int(s) for s in args.sizes.split(",")], args.frames)
    sys.stdout.write(common.RESULT_MARK + json.dumps(result) + "\n")


if __name__ == "__main__":
    main()
