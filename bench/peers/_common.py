"""What every peer script shares (numpy only: it runs in the bench venv and in Facet's venv).

The work each runner does is fixed here, so that Facet, the floor and the peers draw the same
picture: the same binary STL file, the same camera (Facet's ``iso`` thumbnail view: azimuth 45°,
elevation 35.26°, vertical fov 35°, the bounding sphere filling 1/1.05 of the image), one white
directional light from Facet's default direction, a grey Phong material and 4x MSAA.

A peer script is ``python PEER.py MODE ...`` with MODE one of
- ``warm --mesh F [--mesh F ...] --sizes 256,1024 --frames N``: per mesh and size, the median
  time of render + readback to host memory, after 2 untimed frames;
- ``thumb --mesh F --size N --out P``: one thumbnail, file -> PNG on disk (the runner times the
  whole process);
- ``batch --list L --size N --outdir D``: every file listed in L -> a PNG in D, one process.
It prints one line ``RESULT {json}`` on stdout.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

AZIMUTH = 45.0
ELEVATION = math.degrees(math.atan(1.0 / math.sqrt(2.0)))
FOV_Y = 35.0
FRAME_MARGIN = 1.05
SAMPLES = 4
LIGHT_TOWARDS = np.array([-0.4, 0.6, 0.7]) / np.linalg.norm([-0.4, 0.6, 0.7])  # surface -> light
KA, KD, KS, SHININESS = 0.15, 0.7, 0.3, 11.0
DIFFUSE = (0.8, 0.8, 0.8)
WARMUP = 2
RESULT_MARK = "RESULT "

STL_DTYPE = np.dtype([("normal", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])


# ---------------------------------------------------------------------------------- meshes


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + 5.0**0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        v, f = subdivide(v, f)
        v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v, f


def subdivide(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint subdivision: every triangle becomes four (shared edge midpoints)."""
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    mid = len(v) + inverse.reshape(3, -1).T  # (F, 3): midpoints of edges 01, 12, 20
    v = np.vstack([v, 0.5 * (v[unique[:, 0]] + v[unique[:, 1]])])
    a, b, c = f.T
    ab, bc, ca = mid.T
    faces = np.concatenate([np.c_[a, ab, ca], np.c_[ab, b, bc], np.c_[ca, bc, c], np.c_[ab, bc, ca]])
    return v, faces


def displace(v: np.ndarray, f: np.ndarray, sigma_edges: float, seed: int) -> np.ndarray:
    """A unit sphere's vertices moved along their normals (the radius) by Gaussian noise of
    ``sigma_edges`` mean edge lengths (a fixed seed: the same mesh in every run)."""
    edge = float(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean())
    noise = np.random.default_rng(seed).normal(0.0, sigma_edges * edge, len(v))
    return v * (1.0 + noise)[:, None]


def write_stl(path: str | Path, v: np.ndarray, f: np.ndarray) -> None:
    tri = v[f].astype(np.float32)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    rec = np.zeros(len(f), STL_DTYPE)
    rec["normal"], rec["v"] = n, tri
    with open(path, "wb") as out:
        out.write(b"facet bench".ljust(80, b" ") + np.uint32(len(f)).tobytes())
        out.write(rec.tobytes())


def read_stl(path: str | Path) -> np.ndarray:
    """(F, 3, 3) float32 corners of a binary STL."""
    data = Path(path).read_bytes()
    count = int.from_bytes(data[80:84], "little")
    return np.frombuffer(data, STL_DTYPE, count, 84)["v"]


def rotation(seed: int) -> np.ndarray:
    """A random rotation (QR of a Gaussian matrix), for distinct batch files."""
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


# --------------------------------------------------------------------------------- framing


def bounds(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Facet's bounding sphere: centred on the axis-aligned box, radius the farthest vertex."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    center = 0.5 * (p.min(axis=0) + p.max(axis=0))
    return center, float(np.sqrt(((p - center) ** 2).sum(axis=1).max()))


def framing(center: np.ndarray, radius: float) -> dict[str, Any]:
    """eye, target, up, fov_y (degrees), near, far of Facet's iso view, in the file's units."""
    az, el = math.radians(AZIMUTH), math.radians(ELEVATION)
    direction = np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
    distance = FRAME_MARGIN / math.sin(math.radians(FOV_Y) / 2.0)
    near = max(distance - 1.0, 0.0) * 0.98 * radius
    return {"eye": center + direction * distance * radius, "target": np.asarray(center, float),
            "up": np.array([0.0, 1.0, 0.0]), "fov_y": FOV_Y, "near": near,
            "far": (distance + 1.0) * 1.02 * radius, "distance": distance * radius}


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    f = (target - eye) / np.linalg.norm(target - eye)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    t = 1.0 / math.tan(math.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = t / aspect, t
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


# ------------------------------------------------------------------------------ the driver


class Peer(Protocol):
    def load(self, path: str) -> None: ...  # parse the file, set camera and light for it
    def resize(self, size: int) -> None: ...
    def frame(self) -> np.ndarray: ...  # render + readback to host memory
    def save(self, out: str) -> None: ...  # render + write the PNG (the peer's own writer)


def median_ms(samples: Sequence[float]) -> float:
    return statistics.median(samples) * 1e3


def _warm(make: Callable[[int], Peer], meshes: list[str], sizes: list[int], frames: int) -> dict:
    rows = []
    peer = make(sizes[0])
    for mesh in meshes:
        t0 = time.perf_counter()
        peer.load(mesh)
        load_s = time.perf_counter() - t0
        for size in sizes:
            peer.resize(size)
            for _ in range(WARMUP):
                peer.frame()
            samples, cpu = [], []
            for _ in range(frames):
                t, c = time.perf_counter(), time.process_time()
                peer.frame()
                samples.append(time.perf_counter() - t)
                cpu.append(time.process_time() - c)
            rows.append({"mesh": Path(mesh).stem, "size": size, "ms": median_ms(samples),
                         "ms_p90": sorted(samples)[int(0.9 * (len(samples) - 1))] * 1e3,
                         "cpu_ms": median_ms(cpu), "frames": frames, "load_s": load_s,
                         **getattr(peer, "extra", {})})
    return {"warm": rows}


def _batch(make: Callable[[int], Peer], listing: str, size: int, outdir: str) -> dict:
    files = [line for line in Path(listing).read_text().splitlines() if line]
    t0 = time.perf_counter()
    peer = make(size)
    for path in files:
        peer.load(path)
        peer.save(str(Path(outdir) / (Path(path).stem + ".png")))
    return {"count": len(files), "elapsed_s": time.perf_counter() - t0}


def run(make: Callable[[int], Peer], argv: list[str] | None = None) -> None:
    """The command line every peer script shares (see the module docstring)."""
    p = argparse.ArgumentParser()
    p.add_argument("mode", choices=["warm", "thumb", "batch"])
    p.add_argument("--mesh", action="append", default=[])
    p.add_argument("--sizes", default="256")
    p.add_argument("--size", type=int, default=256)
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--out")
    p.add_argument("--list")
    p.add_argument("--outdir")
    args = p.parse_args(argv)
    if args.mode == "warm":
        result = _warm(make, args.mesh, [int(s) for s in args.sizes.split(",")], args.frames)
    elif args.mode == "thumb":
        peer = make(args.size)
        peer.load(args.mesh[0])
        peer.save(args.out)
        result = {"ok": True}
    else:
        result = _batch(make, args.list, args.size, args.outdir)
    sys.stdout.write(RESULT_MARK + json.dumps(result) + "\n")
    sys.stdout.flush()
