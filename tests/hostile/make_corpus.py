"""Writes the hostile-input corpus (tests/hostile/*.stl|obj|ply|off|glb|gltf|3mf|step|igs|brep) and
expected.json.

Each file is small (< 64 KiB) and deterministic (fixed seeds). Files that must be large to be what
they are (an OBJ face line with 10^7 vertices, a glTF with 10^6 nodes) or whose bytes depend on the
zlib at hand (a deflated 3MF zip bomb) are not committed: ``generated()`` builds them at test time;
expected.json lists them with ``"generated": true``.

Every file is refused both ways it is replayed (tests/service/test_hostile.py): loaded by path (the
files it names beside itself are looked for in its folder: app/mesh/siblings.py) and uploaded alone
(self-contained). An OBJ whose ``mtllib`` points out of its folder is not refused by path (the MTL
is ignored with a note), so those cases are tested in tests/mesh/test_siblings.py instead.

    .venv/bin/python tests/hostile/make_corpus.py      # rewrite the corpus (then commit it)
"""

from __future__ import annotations

import io
import json
import random
import struct
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
TRIANGLE = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)]
OBJ_TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"


# ------------------------------------------------------------------------------------ builders


def stl_binary(triangles: list[list[tuple[float, float, float]]], count: int | None = None,
               header: bytes = b"facet hostile corpus") -> bytes:
    """A binary STL; ``count`` (signed 32-bit allowed) overrides the true triangle count."""
    n = len(triangles) if count is None else count
    out = header.ljust(80, b"\0")[:80] + struct.pack("<i" if n < 0 else "<I", n)
    for tri in triangles:
        out += struct.pack("<3f", 0.0, 0.0, 1.0)
        for vertex in tri:
            out += struct.pack("<3f", *vertex)
        out += b"\0\0"
    return out


def ply_header(fmt: str, vertices: int, faces: int) -> bytes:
    return (
        f"ply\nformat {fmt} 1.0\nelement vertex {vertices}\nproperty float x\nproperty float y\n"
        f"property float z\nelement face {faces}\nproperty list uchar int vertex_indices\nend_header\n"
    ).encode()


def glb(document: dict, binary: bytes | None = None) -> bytes:
    """A GLB container: the JSON chunk, then the BIN chunk if any (both 4-byte aligned)."""
    text = json.dumps(document, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text
    if binary is not None:
        binary += b"\0" * (-len(binary) % 4)
        chunks += struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def triangle_gltf(**changes: object) -> tuple[dict, bytes]:
    """A valid one-triangle glTF document and its buffer (positions then uint16 indices)."""
    positions = b"".join(struct.pack("<3f", *v) for v in TRIANGLE)
    indices = struct.pack("<3H", 0, 1, 2) + b"\0\0"
    document: dict = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "buffers": [{"byteLength": len(positions) + len(indices)}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": len(positions)},
            {"buffer": 0, "byteOffset": len(positions), "byteLength": 6},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"},
        ],
    }
    document.update(changes)
    return document, positions + indices


THREEMF_CORE = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"
THREEMF_RELS = ('<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.openxmlformats.org/'
                'package/2006/relationships"><Relationship Target="/3D/3dmodel.model" Id="rel0" Type="http://'
                'schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>')
BILLION_LAUGHS = ('<!DOCTYPE model [<!ENTITY lol0 "lol">'
                  + "".join(f'<!ENTITY lol{i} "{f"&lol{i - 1};" * 10}">' for i in range(1, 10)) + "]>")


def threemf_model(doctype: str = "", x: str = "0") -> bytes:
    """A one-triangle 3MF model part, with an optional DOCTYPE and the first vertex's x."""
    vertices = f'<vertex x="{x}" y="0" z="0"/><vertex x="1" y="0" z="0"/><vertex x="0" y="1" z="0"/>'
    return (f'<?xml version="1.0" encoding="UTF-8"?>{doctype}<model unit="millimeter" xmlns="{THREEMF_CORE}">'
            f'<resources><object id="1" type="model"><mesh><vertices>{vertices}</vertices><triangles>'
            '<triangle v1="0" v2="1" v3="2"/></triangles></mesh></object></resources><build>'
            '<item objectid="1"/></build></model>').encode()


def threemf(model_part: bytes, compression: int = zipfile.ZIP_STORED) -> bytes:
    """A 3MF package (ZIP) with fixed timestamps; stored entries unless ``compression``."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in (("_rels/.rels", THREEMF_RELS.encode()), ("3D/3dmodel.model", model_part)):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = compression
            z.writestr(info, data)
    return buf.getvalue()


def threemf_zip_bomb() -> bytes:
    """A model part of 48 MiB of spaces, deflated about 1000 times (the bytes depend on zlib)."""
    return threemf(threemf_model()[:-8] + b" " * (48 << 20) + b"</model>", zipfile.ZIP_DEFLATED)


def gltf_with_uri(uri: str) -> bytes:
    return json.dumps(triangle_gltf(buffers=[{"byteLength": 44, "uri": uri}])[0]).encode()


def triangle_glb(edit: Callable[[dict], None] | None = None) -> bytes:
    document, binary = triangle_gltf()
    if edit is not None:
        edit(document)
    return glb(document, binary)


def _set(path: str, value: object) -> Callable[[dict], None]:
    def edit(document: dict) -> None:
        node: object = document
        parts = path.split(".")
        for part in parts[:-1]:
            node = node[int(part)] if isinstance(node, list) else node[part]  # type: ignore[index]
        last = parts[-1]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value  # type: ignore[index]

    return edit


def _dag_bomb(document: dict) -> None:
    # node 0 -> 1000 x node 1 -> 1000 x node 2 (the triangle): 10^6 instances in a few kB
    document["nodes"] = [{"children": [1] * 1000}, {"children": [2] * 1000}, {"mesh": 0}]


def _cycle(document: dict) -> None:
    document["nodes"] = [{"children": [1]}, {"children": [2], "mesh": 0}, {"children": [0]}]


def _bufferless(document: dict) -> None:
    del document["accessors"][0]["bufferView"]
    document["accessors"][0]["count"] = 1_000_000_000


def nan_glb() -> bytes:
    document, binary = triangle_gltf()
    return glb(document, struct.pack("<3f", float("nan"), 0.0, 0.0) + binary[12:])


def step_document(data: str) -> bytes:
    """A STEP (ISO 10303-21) file: header, then the DATA section ``data``."""
    header = ("ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION(('hostile'),'2;1');\n"
              "FILE_NAME('h','',(''),(''),'','','');\nFILE_SCHEMA(('AUTOMOTIVE_DESIGN'));\nENDSEC;\n")
    return (header + "DATA;\n" + data + "ENDSEC;\nEND-ISO-10303-21;\n").encode()


def step_assembly(links: list[tuple[int, int]]) -> bytes:
    """Product definitions #1.. linked by NEXT_ASSEMBLY_USAGE_OCCURRENCE (parent, child) pairs."""
    lines = [f"#{1000 + i}=NEXT_ASSEMBLY_USAGE_OCCURRENCE('{i}','n','',#{a},#{b},$);\n"
             for i, (a, b) in enumerate(links)]
    nodes = sorted({n for link in links for n in link})
    lines += [f"#{n}=PRODUCT_DEFINITION('p{n}','',#999,#998);\n" for n in nodes]
    return step_document("".join(lines))


def _random(magic: bytes, size: int, seed: int) -> bytes:
    rng = random.Random(seed)
    return magic + bytes(rng.randrange(256) for _ in range(size))


# ------------------------------------------------------------------------------------ the corpus

NAN, INF = float("nan"), float("inf")

# name -> (bytes, expected status, a substring of the message, what it is)
CORPUS: dict[str, tuple[bytes, int, str, str]] = {
    "stl_count_max_84_bytes.stl": (
        stl_binary([], count=2**32 - 1), 422, "not a valid STL",
        "binary STL whose header claims 2^32-1 triangles, 84 bytes long"),
    "stl_count_max_solid_header.stl": (
        stl_binary([], count=2**32 - 1, header=b"solid fake binary"), 422, "triangles",
        "the same, with a header starting 'solid' (read as ASCII)"),
    "stl_count_negative.stl": (
        stl_binary([TRIANGLE], count=-(2**31)), 422, "not a valid STL",
        "binary STL with a signed count of -2^31 and one triangle"),
    "stl_count_minus_one.stl": (
        stl_binary([TRIANGLE, TRIANGLE], count=-1), 422, "not a valid STL",
        "binary STL with count -1 (0xffffffff) and two triangles"),
    "stl_ascii_billion_truncated.stl": (
        b"solid billion_facets_1000000000\n" + b"facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n"
        b"  vertex 1 0 0\n  vertex 0 1 0\n endloop\nendfacet\n" * 3
        + b"facet normal 0 0 1\n outer loop\n  vertex 0 0 0\n  vertex 1 0",
        422, "triangles", "ASCII STL claiming a billion facets, body cut off mid-vertex"),
    "stl_nan.stl": (
        stl_binary([[(NAN, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)]]), 422, "non-finite",
        "binary STL with a NaN coordinate"),
    "stl_inf.stl": (
        stl_binary([[(INF, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, -INF, 0.0)]]), 422, "non-finite",
        "binary STL with infinite coordinates"),
    "stl_one_point.stl": (
        stl_binary([[(2.0, 2.0, 2.0)] * 3] * 4), 422, "one point", "every vertex at one point"),
    "stl_random_solid.stl": (
        _random(b"solid ", 4000, 1), 422, "triangles", "'solid' then random bytes"),
    "stl_random_right_length.stl": (
        _random(b"\0" * 80 + struct.pack("<I", 40), 2000, 2), 422, "non-finite",
        "binary STL of the right length for 40 triangles, random payload"),
    "ply_2e9_vertices_binary.ply": (
        ply_header("binary_little_endian", 2_000_000_000, 1) + b"\0" * 64, 422, "vertices",
        "binary PLY declaring 2e9 vertices, 64 bytes of body"),
    "ply_2e9_vertices_ascii.ply": (
        ply_header("ascii", 2_000_000_000, 1) + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", 422, "vertices",
        "ASCII PLY declaring 2e9 vertices, three given"),
    "ply_2e9_faces.ply": (
        ply_header("binary_little_endian", 3, 2_000_000_000) + struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0),
        413, "limit", "binary PLY declaring 2e9 faces"),
    "ply_nan.ply": (
        ply_header("ascii", 3, 1) + b"nan 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", 422, "non-finite",
        "ASCII PLY with a NaN coordinate"),
    "ply_random.ply": (_random(b"ply\n", 4000, 3), 422, "PLY", "'ply' then random bytes"),
    "obj_index_out_of_range.obj": (
        (OBJ_TRIANGLE + "f 1 2 99\n").encode(), 422, "index", "a face refers to vertex 99 of 3"),
    "obj_index_negative.obj": (
        (OBJ_TRIANGLE + "f -1 -2 -9\n").encode(), 422, "index",
        "a relative index reaching before the first vertex"),
    "obj_index_zero.obj": ((OBJ_TRIANGLE + "f 0 1 2\n").encode(), 422, "index 0", "a face uses index 0"),
    "obj_inf.obj": (b"v 0 0 inf\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", 422, "non-finite", "an infinite coordinate"),
    "obj_one_point.obj": (
        b"v 1 1 1\nv 1 1 1\nv 1 1 1\nf 1 2 3\n", 422, "one point", "all vertices at one point"),
    "obj_random.obj": (_random(b"v 0 0 0\nf ", 4000, 4), 422, "OBJ", "a vertex, 'f ', then random bytes"),
    "off_2e9_faces.off": (b"OFF\n3 2000000000 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", 413, "limit",
                          "OFF declaring 2e9 faces"),
    "off_2e9_vertices.off": (b"OFF\n2000000000 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", 422, "vertices",
                             "OFF declaring 2e9 vertices"),
    "off_random.off": (_random(b"OFF\n", 4000, 5), 422, "OFF", "'OFF' then random bytes"),
    "glb_accessor_count_1e9.glb": (
        triangle_glb(_set("accessors.0.count", 1_000_000_000)), 422, "accessor",
        "GLB whose position accessor claims 1e9 vertices"),
    "glb_bufferless_accessor_1e9.glb": (
        triangle_glb(_bufferless),
        413, "accessor", "GLB with a bufferless (zero-filled) accessor of 1e9 vertices"),
    "glb_bufferview_out_of_range.glb": (
        triangle_glb(_set("bufferViews.0.byteOffset", 1 << 40)), 422, "buffer view",
        "GLB with a buffer view 1 TiB past its buffer"),
    "glb_bufferview_bad_buffer.glb": (
        triangle_glb(_set("bufferViews.0.buffer", 7)), 422, "buffer", "a buffer view of buffer 7 of 1"),
    "glb_node_cycle.glb": (triangle_glb(_cycle), 422, "cycle", "GLB whose nodes form a cycle"),
    "glb_instances_1e6.glb": (
        triangle_glb(_dag_bomb), 422, "parent",
        "GLB instancing one triangle 10^6 times through repeated children"),
    "glb_uri_file.glb": (
        triangle_glb(_set("buffers.0.uri", "file:///etc/passwd")), 422, "external",
        "GLB whose buffer uri is file:///etc/passwd"),
    "glb_uri_loopback.glb": (
        triangle_glb(_set("buffers.0.uri", "http://127.0.0.1:9/x.bin")), 422, "external",
        "GLB whose buffer uri is http://127.0.0.1:9/x.bin"),
    "gltf_uri_file.gltf": (
        json.dumps(triangle_gltf(buffers=[{"byteLength": 44, "uri": "file:///etc/passwd"}])[0]).encode(),
        422, "external", "glTF whose buffer uri is file:///etc/passwd"),
    "gltf_uri_loopback.gltf": (
        json.dumps(triangle_gltf(buffers=[{"byteLength": 44, "uri": "http://127.0.0.1:9/x.bin"}])[0]).encode(),
        422, "external", "glTF whose buffer uri is a loopback URL"),
    "gltf_uri_dotdot.gltf": (
        json.dumps(triangle_gltf(buffers=[{"byteLength": 44, "uri": "../../etc/passwd"}])[0]).encode(),
        422, "external", "glTF whose buffer uri climbs out with ../"),
    "gltf_uri_absolute.gltf": (
        gltf_with_uri("/etc/passwd"), 422, "external", "glTF whose buffer uri is an absolute path"),
    "gltf_uri_backslash.gltf": (
        gltf_with_uri("..\\..\\etc\\passwd"), 422, "external", "glTF whose buffer uri climbs out with ..\\"),
    "gltf_uri_percent_dotdot.gltf": (
        gltf_with_uri("%2e%2e/%2e%2e/etc/passwd"), 422, "external",
        "glTF whose buffer uri climbs out with percent-encoded ../"),
    "gltf_uri_missing.gltf": (
        gltf_with_uri("absent.bin"), 422, "external", "glTF whose buffer file is not beside it"),
    "glb_uri_dotdot.glb": (
        triangle_glb(_set("buffers.0.uri", "../../etc/passwd")), 422, "external",
        "GLB whose buffer uri climbs out with ../"),
    "3mf_billion_laughs.3mf": (
        threemf(threemf_model(BILLION_LAUGHS, "&lol9;")), 422, "DTD", "3MF model part with an entity bomb"),
    "3mf_xxe.3mf": (
        threemf(threemf_model('<!DOCTYPE model [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>', "&xxe;")),
        422, "DTD", "3MF model part with an external entity (XXE)"),
    "3mf_random.3mf": (_random(b"PK\x03\x04", 4000, 7), 422, "3MF", "ZIP magic, then random bytes"),
    "glb_random.glb": (
        _random(struct.pack("<4sII", b"glTF", 2, 4012), 4000, 6), 422, "GLB", "GLB magic, then random bytes"),
    "glb_nan.glb": (nan_glb(), 422, "non-finite", "GLB with a NaN position"),
    "empty.stl": (b"", 422, "empty", "an empty file"),
    "empty.obj": (b"", 422, "empty", "an empty file"),
    "empty.ply": (b"", 422, "empty", "an empty file"),
    "empty.glb": (b"", 422, "empty", "an empty file"),
    "step_truncated.step": (
        step_assembly([(1, 2)])[:-40], 422, "truncated", "a STEP file cut off before END-ISO-10303-21;"),
    "step_random.step": (
        _random(b"ISO-10303-21;\n", 4000, 8), 422, "binary", "STEP magic, then random bytes"),
    "step_assembly_bomb.step": (
        step_assembly([(level, level + 1) for level in range(1, 11) for _ in range(10)]), 413, "instances",
        "an entity bomb: 10 assembly levels, each placing the next 10 times (10^10 instances)"),
    "step_assembly_cycle.step": (
        step_assembly([(1, 2), (2, 3), (3, 1)]), 422, "contains itself", "an assembly containing itself"),
    "iges_truncated.igs": (
        b"hostile".ljust(72) + b"S      1\n", 422, "truncated", "an IGES Start record and nothing more"),
    "brep_random.brep": (
        _random(b"DBRep_DrawableShape\n\nCASCADE Topology V1, (c) Matra-Datavision\n", 4000, 9), 422,
        "binary", "BREP magic, then random bytes"),
}


def huge_polygon_obj() -> bytes:
    """One face line with 10^7 + 2 vertex indices (a fan of 10^7 triangles): 20 MB."""
    return (OBJ_TRIANGLE + "f 1 2 3").encode() + b" 3" * (10**7 - 1) + b"\n"


def huge_polygon_obj_cr() -> bytes:
    """The same face line in a file whose lines end with a lone CR (one line to trimesh): 20 MB."""
    return (OBJ_TRIANGLE.replace("\n", "\r") + "f 1 2 3").encode() + b" 3" * (10**7 - 1) + b"\r"


def huge_polygon_obj_mtllib_words() -> bytes:
    """A face line of 2e6 ``3 mtllib`` words: the path loader looks for mtllib lines before the
    precheck, and must not scan such a line once per word: 18 MB."""
    return (OBJ_TRIANGLE + "f 1 2 3").encode() + b" 3 mtllib" * 2_000_000 + b"\n"


def flat_instances_gltf() -> bytes:
    """A glTF whose scene has 10^6 nodes, each instancing the one triangle: 13 MB of JSON."""
    document, binary = triangle_gltf()
    document["nodes"] = [{"mesh": 0}] * 10**6
    document["scenes"] = [{"nodes": list(range(10**6))}]
    return glb(document, binary)


# name -> (builder, expected status, substring, what)
GENERATED: dict[str, tuple[Callable[[], bytes], int, str, str]] = {
    "obj_face_line_1e7.obj": (huge_polygon_obj, 413, "limit", "one OBJ face line of 10^7 triangles (20 MB)"),
    "obj_face_line_cr_1e7.obj": (
        huge_polygon_obj_cr, 413, "limit", "that face line in a file whose lines end with a lone CR (20 MB)"),
    "obj_face_line_mtllib_words.obj": (
        huge_polygon_obj_mtllib_words, 413, "limit", "a face line of 2e6 'mtllib' words (18 MB)"),
    "glb_flat_instances_1e6.glb": (flat_instances_gltf, 413, "JSON", "10^6 nodes instancing one triangle"),
    "3mf_zip_bomb.3mf": (threemf_zip_bomb, 413, "zip bomb", "3MF model part inflating ~1000 times (48 MiB)"),
}


def generated() -> dict[str, bytes]:
    return {name: build() for name, (build, *_rest) in GENERATED.items()}


def expected() -> dict[str, dict[str, object]]:
    out: dict[str, dict[str, object]] = {}
    for name, (_, status, reason, what) in CORPUS.items():
        out[name] = {"status": status, "reason": reason, "what": what, "generated": False}
    for name, (_, status, reason, what) in GENERATED.items():
        out[name] = {"status": status, "reason": reason, "what": what, "generated": True}
    return out


SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb", ".gltf", ".3mf", ".step", ".igs", ".brep")


def main() -> int:
    for old in HERE.iterdir():
        if old.is_file() and old.suffix in SUFFIXES:
            old.unlink()
    for name, (data, *_rest) in CORPUS.items():
        assert len(data) < 64 * 1024, name
        (HERE / name).write_bytes(data)
    text = json.dumps(expected(), indent=1, sort_keys=True) + "\n"
    (HERE / "expected.json").write_text(text)
    print(f"wrote {len(CORPUS)} files and expected.json ({len(GENERATED)} more are built at test time)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
