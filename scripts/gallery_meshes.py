"""The mesh files of the gallery's upload shots, made here (no third-party assets): a bolt as an
OBJ with its MTL (two parts), three shapes as a glTF with its .bin (three primitives, three
baseColorFactors), a vertex-coloured PLY sphere, and the same bolt as a plain STL (a CAD part:
flat faces meeting at hard edges, a faceted round shank)."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import trimesh


def _bolt() -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    head = trimesh.creation.cylinder(radius=1.0, height=0.7, sections=6)  # a hexagonal head
    head.apply_translation([0.0, 0.0, 0.35])
    shank = trimesh.creation.cylinder(radius=0.5, height=2.4, sections=32)
    shank.apply_translation([0.0, 0.0, -1.2])
    turn = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])
    return head.apply_transform(turn), shank.apply_transform(turn)


def write_obj_mtl(folder: Path) -> None:
    head, shank = _bolt()
    lines = ["mtllib bolt.mtl"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in np.vstack([head.vertices, shank.vertices])]
    lines.append("usemtl steel")
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in head.faces]
    lines.append("usemtl brass")
    offset = len(head.vertices) + 1
    lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in shank.faces]
    (folder / "bolt.obj").write_text("\n".join(lines) + "\n")
    (folder / "bolt.mtl").write_text(
        "newmtl steel\nKa 0.55 0.6 0.7\nKd 0.55 0.6 0.7\nKs 0.8 0.8 0.8\nNs 60\nillum 2\n"
        "newmtl brass\nKa 0.78 0.57 0.11\nKd 0.78 0.57 0.11\nKs 0.6 0.5 0.3\nNs 30\nillum 2\n"
    )
    trimesh.util.concatenate([head, shank]).export(folder / "bolt.stl")


def write_gltf(folder: Path) -> None:
    shapes = [
        (trimesh.creation.box(extents=[1.2, 1.2, 1.2]).apply_translation([-1.6, 0, 0]), [0.85, 0.12, 0.1]),
        (trimesh.creation.icosphere(subdivisions=3, radius=0.75), [0.1, 0.65, 0.2]),
        (trimesh.creation.capsule(height=1.0, radius=0.5, count=[24, 24]).apply_translation([1.6, 0, -0.5]),
         [0.12, 0.3, 0.9]),
    ]
    blob, views, accessors, primitives, materials = b"", [], [], [], []
    for i, (mesh, color) in enumerate(shapes):
        positions = np.asarray(mesh.vertices, np.float32)
        indices = np.asarray(mesh.faces, np.uint32).ravel()
        for data, target in ((positions.tobytes(), 34962), (indices.tobytes(), 34963)):
            views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data), "target": target})
            blob += data + b"\0" * (-len(data) % 4)
        accessors.append({"bufferView": 2 * i, "componentType": 5126, "count": len(positions), "type": "VEC3",
                          "min": positions.min(axis=0).tolist(), "max": positions.max(axis=0).tolist()})
        accessors.append({"bufferView": 2 * i + 1, "componentType": 5125, "count": len(indices),
                          "type": "SCALAR"})
        primitives.append({"attributes": {"POSITION": 2 * i}, "indices": 2 * i + 1, "material": i})
        materials.append({"name": ["red", "green", "blue"][i],
                          "pbrMetallicRoughness": {"baseColorFactor": [*color, 1.0], "metallicFactor": 0.0,
                                                   "roughnessFactor": 0.5}})
    document = {"asset": {"version": "2.0", "generator": "facet scripts/gallery_meshes.py"},
                "buffers": [{"uri": "shapes.bin", "byteLength": len(blob)}], "bufferViews": views,
                "accessors": accessors, "materials": materials, "meshes": [{"primitives": primitives}],
                "nodes": [{"mesh": 0}], "scenes": [{"nodes": [0]}], "scene": 0}
    (folder / "shapes.gltf").write_text(json.dumps(document, indent=1) + "\n")
    (folder / "shapes.bin").write_bytes(blob)


def write_ply(folder: Path) -> None:
    sphere = trimesh.creation.icosphere(subdivisions=4)
    rgb = np.clip(np.rint(255 * (0.5 + 0.5 * sphere.vertices)), 0, 255).astype(np.uint8)
    header = ("ply\nformat binary_little_endian 1.0\n"
              f"element vertex {len(sphere.vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\n"
              f"element face {len(sphere.faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    body = b"".join(struct.pack("<fffBBB", *v, *c) for v, c in zip(sphere.vertices, rgb, strict=True))
    body += b"".join(struct.pack("<Biii", 3, *f) for f in sphere.faces)
    (folder / "colours.ply").write_bytes(header.encode() + body)


def write_all(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    write_obj_mtl(folder)
    write_gltf(folder)
    write_ply(folder)
