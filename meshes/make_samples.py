"""Generate meshes/samples/: one small legal file per format the readers take (STL, OBJ + its MTL,
PLY, OFF, GLB, glTF, 3MF), all the same tetrahedron, with a material or vertex colours where the
format has them.

    .venv/bin/python meshes/make_samples.py

A render worker loads every sample once at start-up (app/pool/child.py: lazy imports happen before
uploads are parsed under the sandbox guard), and tests/hostile/replay.py uses them as its
calibration (the CPU time of a legal file of the same format). The bytes are written by hand, not
exported through trimesh (whose 3MF writer needs networkx, a dev-only dependency), so they are the
same on every machine: the script is deterministic and tests/mesh/test_samples.py checks the
committed files against it.
"""

from __future__ import annotations

import base64
import json
import struct
import sys
import zipfile
from io import BytesIO
from pathlib import Path

HERE = Path(__file__).resolve().parent / "samples"

# A tetrahedron, outward-wound (counter-clockwise seen from outside), Y up.
VERTICES = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
FACES = ((0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3))
COLORS = ((230, 57, 70), (42, 157, 143), (233, 196, 106), (38, 70, 83))  # per vertex, sRGB bytes


def _normal(face: tuple[int, int, int]) -> tuple[float, float, float]:
    a, b, c = (VERTICES[i] for i in face)
    u = [b[k] - a[k] for k in range(3)]
    w = [c[k] - a[k] for k in range(3)]
    n = (u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0])
    length = sum(x * x for x in n) ** 0.5
    return (n[0] / length, n[1] / length, n[2] / length)


def stl() -> bytes:
    """Binary STL: an 80-byte header, the count, 50 bytes per triangle."""
    out = [b"facet sample tetrahedron".ljust(80, b" "), struct.pack("<I", len(FACES))]
    for face in FACES:
        corners = [c for i in face for c in VERTICES[i]]
        out.append(struct.pack("<12fH", *_normal(face), *corners, 0))
    return b"".join(out)


def obj() -> bytes:
    """OBJ with two materials from tetra.mtl (usemtl switches the part)."""
    lines = ["# facet sample tetrahedron", "mtllib tetra.mtl"]
    lines += [f"v {x:g} {y:g} {z:g}" for x, y, z in VERTICES]
    for index, face in enumerate(FACES):
        if index in (0, 2):
            lines.append("usemtl " + ("red" if index == 0 else "teal"))
        lines.append("f " + " ".join(str(i + 1) for i in face))
    return ("\n".join(lines) + "\n").encode()


def mtl() -> bytes:
    return (
        b"newmtl red\nKa 0.08 0.01 0.01\nKd 0.8 0.1 0.1\nKs 0.5 0.5 0.5\nNs 40\n\n"
        b"newmtl teal\nKa 0.01 0.06 0.05\nKd 0.1 0.6 0.5\nKs 0.2 0.2 0.2\nNs 10\n"
    )


def ply() -> bytes:
    """Binary little-endian PLY with per-vertex colours."""
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment facet sample tetrahedron\n"
        f"element vertex {len(VERTICES)}\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {len(FACES)}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()
    body = b"".join(struct.pack("<3f3B", *v, *c) for v, c in zip(VERTICES, COLORS, strict=True))
    body += b"".join(struct.pack("<B3i", 3, *face) for face in FACES)
    return header + body


def off() -> bytes:
    lines = ["OFF", "# facet sample tetrahedron", f"{len(VERTICES)} {len(FACES)} 0"]
    lines += [f"{x:g} {y:g} {z:g}" for x, y, z in VERTICES]
    lines += ["3 " + " ".join(map(str, face)) for face in FACES]
    return ("\n".join(lines) + "\n").encode()


def _gltf_document(buffer: dict[str, object]) -> tuple[dict[str, object], bytes]:
    """A glTF 2.0 document of the tetrahedron (float positions, uint16 indices) and its buffer."""
    positions = b"".join(struct.pack("<3f", *v) for v in VERTICES)
    indices = b"".join(struct.pack("<3H", *face) for face in FACES)
    indices += b"\0" * (-len(indices) % 4)
    binary = positions + indices
    document: dict[str, object] = {
        "asset": {"version": "2.0", "generator": "facet meshes/make_samples.py"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "tetra"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
        "materials": [{"name": "amber", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.6, 0.1, 1.0]}}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(VERTICES), "type": "VEC3",
             "min": [0.0, 0.0, 0.0], "max": [1.0, 1.0, 1.0]},
            {"bufferView": 1, "componentType": 5123, "count": 3 * len(FACES), "type": "SCALAR"},
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(positions), "target": 34962},
            {"buffer": 0, "byteOffset": len(positions), "byteLength": 6 * len(FACES), "target": 34963},
        ],
        "buffers": [{"byteLength": len(binary), **buffer}],
    }
    return document, binary


def glb() -> bytes:
    """GLB: the 12-byte header, a JSON chunk (space-padded) and a BIN chunk."""
    document, binary = _gltf_document({})
    text = json.dumps(document, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text
    chunks += struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def gltf() -> bytes:
    """glTF JSON with its buffer embedded as a base64 data: URI (self-contained)."""
    _, binary = _gltf_document({})
    uri = "data:application/octet-stream;base64," + base64.b64encode(binary).decode()
    document, _ = _gltf_document({"uri": uri})
    return (json.dumps(document, indent=1) + "\n").encode()


_CONTENT_TYPES = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
    '<Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>'
    '<Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>'
    "</Types>\n"
)
_RELS = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
    '<Relationship Target="/3D/3dmodel.model" Id="rel0" '
    'Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>\n'
)


def threemf() -> bytes:
    """3MF: an OPC zip (fixed timestamps, so the bytes repeat) with one object and two base materials."""
    vertices = "".join(f'<vertex x="{x:g}" y="{y:g}" z="{z:g}"/>' for x, y, z in VERTICES)
    triangles = "".join(
        f'<triangle v1="{a}" v2="{b}" v3="{c}" pid="1" p1="{i % 2}"/>' for i, (a, b, c) in enumerate(FACES)
    )
    model = (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<model unit="millimeter" xml:lang="en-US" '
        'xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">'
        '<resources><basematerials id="1"><base name="red" displaycolor="#E63946"/>'
        '<base name="teal" displaycolor="#2A9D8F"/></basematerials>'
        f'<object id="2" type="model"><mesh><vertices>{vertices}</vertices>'
        f"<triangles>{triangles}</triangles></mesh></object></resources>"
        '<build><item objectid="2"/></build></model>\n'
    )
    out = BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as package:
        for name, text in (("[Content_Types].xml", _CONTENT_TYPES), ("_rels/.rels", _RELS),
                           ("3D/3dmodel.model", model)):
            package.writestr(zipfile.ZipInfo(name, date_time=(2024, 1, 1, 0, 0, 0)), text,
                             compress_type=zipfile.ZIP_DEFLATED)
    return out.getvalue()


# file name -> its bytes; the mesh files come first, the sibling MTL last
SAMPLES = {
    "tetra.stl": stl, "tetra.obj": obj, "tetra.ply": ply, "tetra.off": off,
    "tetra.glb": glb, "tetra.gltf": gltf, "tetra.3mf": threemf, "tetra.mtl": mtl,
}


def main() -> int:
    HERE.mkdir(exist_ok=True)
    for name, build in SAMPLES.items():
        (HERE / name).write_bytes(build())
    print(f"wrote {len(SAMPLES)} files to {HERE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
