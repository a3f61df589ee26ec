"""The file's own materials (DESIGN.md §3 "Materials from the file", docs/formats.md): OBJ+MTL,
glTF/GLB, PLY, OFF, binary STL and 3MF, each written here, give the expected parts, the part of each
triangle and linear colours; a file without materials keeps its content hash and has none."""

from __future__ import annotations

import base64
import io
import json
import random
import struct
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh
from numpy.testing import assert_allclose, assert_array_equal

from app.mesh import MeshError, load_mesh
from app.mesh.content_hash import content_digest
from app.mesh.parsed import FileMaterial

LEFT = [(-2.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (-2.0, 1.0, 0.0)]
RIGHT = [(1.0, 0.0, 0.0), (2.0, 0.0, 0.0), (2.0, 1.0, 0.0)]


def srgb(byte: float) -> float:
    c = byte / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def side_parts(mesh) -> dict[str, set[str]]:
    """Which part names the triangles left (x < 0 in the file's units) and right of it have."""
    centroids = mesh.vertices[mesh.faces].mean(axis=1) * mesh.radius + mesh.center
    names = mesh.materials.names
    out: dict[str, set[str]] = {"left": set(), "right": set()}
    for x, part in zip(centroids[:, 0], mesh.materials.face_parts, strict=True):
        out["left" if x < 0 else "right"].add(names[part])
    return out


def by_name(mesh) -> dict[str, FileMaterial]:
    return {part.name: part for part in mesh.materials.parts}


# ------------------------------------------------------------------------------------ OBJ + MTL

TWO_OBJ = ("mtllib two.mtl\nv -2 0 0\nv -1 0 0\nv -2 1 0\nv 1 0 0\nv 2 0 0\nv 2 1 0\nv -3 0 0\n"
           "usemtl red\nf 1 2 3\nusemtl blue\nf 4 5 6\nusemtl red\nf 1 3 7\n")
TWO_MTL = ("# red and blue\nnewmtl red\nKa 0.2 0 0\nKd 0.8 0 0\nKs 0.5 0.25 0.5\nNs 100\nillum 2\n"
           "newmtl blue\nKd 0 0 1\nKs 1 1 1\nNs 10\nillum 1\nd 0.5\n")


def test_obj_mtl_two_parts_red_and_blue(tmp_path):
    (tmp_path / "two.obj").write_text(TWO_OBJ)
    (tmp_path / "two.mtl").write_text(TWO_MTL)
    mesh = load_mesh(tmp_path / "two.obj")
    assert sorted(mesh.materials.names) == ["blue", "red"]
    assert side_parts(mesh) == {"left": {"red"}, "right": {"blue"}}
    assert mesh.triangle_count == 3 and mesh.materials.corner_colors is None
    red, blue = by_name(mesh)["red"], by_name(mesh)["blue"]
    # Kd·Od, Ka·Od, Ks·Os are the file's: Od = Kd/max(Kd), kd = max(Kd), Os = Ks/max(Ks), ks = max(Ks)
    assert red == FileMaterial("red", (1.0, 0.0, 0.0), (1.0, 0.5, 1.0), ka=0.2, kd=0.8, ks=0.5, m=100.0)
    assert blue == FileMaterial("blue", (0.0, 0.0, 1.0), None, ka=None, kd=1.0, ks=0.0, m=10.0)  # illum 1
    assert mesh.notes == ("material 'blue' is partly transparent (d 0.5, Tr None): drawn opaque",)
    data = TWO_OBJ.encode()
    assert mesh.content_hash == content_digest(data, {"two.mtl": TWO_MTL.encode()})
    assert mesh.content_hash != content_digest(data)
    # the same from bytes with the MTL as a sibling, named as the OBJ names it
    again = load_mesh(data, "obj", siblings={"two.mtl": TWO_MTL.encode()})
    assert again.materials.parts == mesh.materials.parts
    assert_array_equal(again.materials.face_parts, mesh.materials.face_parts)
    assert again.content_hash == mesh.content_hash


def test_obj_without_usemtl_faces_unknown_materials_and_ambient_hue(tmp_path):
    obj = ("mtllib m.mtl\nv -2 0 0\nv -1 0 0\nv -2 1 0\nv 1 0 0\nv 2 0 0\nv 2 1 0\nv 1 5 0\nv 2 5 0\n"
           "v 2 6 0\nf 1 2 3\nusemtl green\nf 4 5 6\nusemtl ghost\nf 7 8 9\n")
    mtl = "newmtl green\nKa 1 1 1\nKd 0 0.5 0\nmap_Kd green.png\nNs 5000000000\n"
    mesh = load_mesh(obj.encode(), "obj", siblings={"m.mtl": mtl.encode()})
    parts = by_name(mesh)
    assert sorted(parts) == ["ghost", "green", "scene"]
    assert parts["scene"] == FileMaterial("scene") and parts["ghost"] == FileMaterial("ghost")
    assert parts["green"] == FileMaterial("green", (0.0, 1.0, 0.0), None, ka=1.0, kd=0.5, ks=None, m=1e9)
    assert side_parts(mesh)["left"] == {"scene"}
    assert any("'green.png' is not used (it was not given beside the mesh)" in note for note in mesh.notes)
    assert any("ghost" in note for note in mesh.notes)
    assert any("Ka" in note and "hue" in note for note in mesh.notes)


def test_obj_without_its_mtl_has_no_materials(tmp_path):
    (tmp_path / "lone.obj").write_text(TWO_OBJ)
    mesh = load_mesh(tmp_path / "lone.obj")
    assert mesh.materials is None
    assert mesh.content_hash == content_digest(TWO_OBJ.encode())
    assert any("two.mtl" in note and "no such file" in note for note in mesh.notes)


# ------------------------------------------------------------------------------------ glTF / GLB


def two_primitive_gltf(
    metallic: float = 0.0, roughness: float = 0.5, colors: bool = False
) -> tuple[dict, bytes]:
    """Two triangles (left, right), one primitive each, materials red and blue; COLOR_0 optional."""
    positions = b"".join(struct.pack("<3f", *v) for v in LEFT + RIGHT)
    views = [{"buffer": 0, "byteOffset": 36 * i, "byteLength": 36} for i in (0, 1)]
    accessors = [{"bufferView": i, "componentType": 5126, "count": 3, "type": "VEC3"} for i in (0, 1)]
    attributes: list[dict] = [{"POSITION": 0}, {"POSITION": 1}]
    binary = positions
    if colors:  # unsigned byte, normalised RGBA, stride 4, on the right triangle
        views.append({"buffer": 0, "byteOffset": 72, "byteLength": 12})
        accessors.append({"bufferView": 2, "componentType": 5121, "normalized": True, "count": 3,
                          "type": "VEC4"})
        attributes[1]["COLOR_0"] = 2
        binary += bytes([255, 0, 0, 255, 0, 255, 0, 128, 0, 0, 51, 255])
    pbr = {"metallicFactor": metallic, "roughnessFactor": roughness}
    document = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"name": "pair", "primitives": [{"attributes": attributes[0], "material": 0},
                                                    {"attributes": attributes[1], "material": 1}]}],
        "materials": [{"name": "red", "pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 1], **pbr}},
                      {"name": "blue", "pbrMetallicRoughness": {"baseColorFactor": [0, 0, 0.5, 1], **pbr}}],
        "buffers": [{"byteLength": len(binary)}], "bufferViews": views, "accessors": accessors,
    }
    return document, binary


def glb(document: dict, binary: bytes, pad_json: bool = True) -> bytes:
    text = json.dumps(document).encode()
    if pad_json:
        text += b" " * (-len(text) % 4)
    binary += b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text
    chunks += struct.pack("<I4s", len(binary), b"BIN\0") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def assert_red_and_blue(mesh, ks: float = 0.04 * 0.75, os_=None, m: float = 2.0 / 0.25**2 - 2.0) -> None:
    assert mesh.materials.names == ["red", "blue"]
    assert side_parts(mesh) == {"left": {"red"}, "right": {"blue"}}
    red, blue = by_name(mesh)["red"], by_name(mesh)["blue"]
    assert red.diffuse_color == (1.0, 0.0, 0.0) and blue.diffuse_color == (0.0, 0.0, 0.5)
    assert red.ka is None and red.kd is None  # the scene's
    for part in (red, blue):
        assert part.ks == pytest.approx(ks) and part.m == pytest.approx(m)
        assert part.specular_color == (os_ if os_ is not None else (1.0, 1.0, 1.0))


def test_gltf_two_primitives_from_a_folder_and_as_glb(tmp_path):
    document, binary = two_primitive_gltf()
    document["buffers"][0]["uri"] = "pair.bin"
    (tmp_path / "pair.gltf").write_text(json.dumps(document))
    (tmp_path / "pair.bin").write_bytes(binary)
    from_folder = load_mesh(tmp_path / "pair.gltf")
    assert_red_and_blue(from_folder)
    text = (tmp_path / "pair.gltf").read_bytes()
    assert from_folder.content_hash == content_digest(text, {"pair.bin": binary})
    del document["buffers"][0]["uri"]
    data = glb(document, binary)
    self_contained = load_mesh(data)
    assert_red_and_blue(self_contained)
    assert self_contained.content_hash == content_digest(data)
    assert self_contained.notes == ()


def test_gltf_metallic_and_roughness_rule():
    document, binary = two_primitive_gltf(metallic=1.0, roughness=0.0)
    mesh = load_mesh(glb(document, binary), "glb")
    red, blue = by_name(mesh)["red"], by_name(mesh)["blue"]
    assert (red.ks, red.specular_color, red.m) == (1.0, (1.0, 0.0, 0.0), 1e9)  # F0 = base colour
    assert (blue.ks, blue.specular_color) == (0.5, (0.0, 0.0, 1.0))
    document, binary = two_primitive_gltf(metallic=0.5, roughness=0.5)  # α = 0.25
    red = by_name(load_mesh(glb(document, binary), "glb"))["red"]
    assert red.ks == pytest.approx(0.52 * 0.75) and red.m == pytest.approx(30.0)
    assert_allclose(red.specular_color, (1.0, 0.02 / 0.52, 0.02 / 0.52))
    document, binary = two_primitive_gltf(metallic=1.0, roughness=1.0)  # glTF's defaults: no highlight
    red = by_name(load_mesh(glb(document, binary), "glb"))["red"]
    assert (red.ks, red.m, red.diffuse_color) == (0.0, 0.0, (1.0, 0.0, 0.0))


def test_glb_with_color_0_gives_corner_colours():
    document, binary = two_primitive_gltf(colors=True)
    mesh = load_mesh(glb(document, binary), "glb")
    assert_red_and_blue(mesh)
    colors = mesh.materials.corner_colors
    right = np.flatnonzero(np.asarray(mesh.materials.names)[mesh.materials.face_parts] == "blue")
    left = np.flatnonzero(np.asarray(mesh.materials.names)[mesh.materials.face_parts] == "red")
    assert_array_equal(colors[left], np.ones((1, 3, 3)))
    corners = mesh.vertices[mesh.faces[right[0]]] * mesh.radius + mesh.center  # which vertex is which
    expected = {(1.0, 0.0): (1, 0, 0), (2.0, 0.0): (0, 1, 0), (2.0, 1.0): (0, 0, 0.2)}  # linear, no alpha
    for corner, color in zip(corners, colors[right[0]], strict=True):
        assert_allclose(color, expected[(round(corner[0], 6), round(corner[1], 6))], atol=1e-6)


def test_gltf_primitives_are_matched_across_meshes_instances_and_skipped_modes():
    document, binary = two_primitive_gltf()
    pair = document["meshes"][0]["primitives"]
    fan = {"attributes": {"POSITION": 1}, "mode": 6, "material": 0}  # trimesh skips fans
    points = {"attributes": {"POSITION": 0}, "mode": 0, "material": 1}  # a point cloud, not drawn
    document["meshes"] = [{"primitives": [fan, points, pair[1]]}, {"name": "x", "primitives": [pair[0]]}]
    left = [1.0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 1.0, 0, 0, 10.0, 0, 1.0]  # mesh 1 again, moved up
    document["nodes"] = [{"mesh": 0}, {"mesh": 1}, {"mesh": 1, "matrix": left}]
    document["scenes"] = [{"nodes": [0, 1, 2]}]
    mesh = load_mesh(glb(document, binary), "glb")
    assert mesh.triangle_count == 3 and mesh.notes == ()
    assert sorted(mesh.materials.names) == ["blue", "red"]
    assert side_parts(mesh) == {"left": {"red"}, "right": {"blue"}}


def test_gltf_textures_are_noted_and_never_read(tmp_path):
    document, binary = two_primitive_gltf()
    document["images"] = [{"uri": "/etc/passwd"}]
    document["textures"] = [{"source": 0}]
    document["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
    mesh = load_mesh(glb(document, binary), "glb")
    assert any("'/etc/passwd' is not used (it is an absolute path)" in note for note in mesh.notes)
    assert_red_and_blue(mesh)


def test_glb_with_an_unpadded_json_chunk_loads_as_trimesh_reads_it():
    document, binary = two_primitive_gltf()
    text = json.dumps(document).encode()
    if len(text) % 4 == 0:
        document["asset"]["generator"] = "x"
    data = glb(document, binary, pad_json=False)
    assert struct.unpack_from("<I", data, 12)[0] % 4 != 0
    assert len(trimesh.load_scene(io.BytesIO(data), file_type="glb").geometry) == 2  # trimesh reads it
    assert_red_and_blue(load_mesh(data, "glb"))
    truncated = data[:-4]
    with pytest.raises(MeshError) as info:
        load_mesh(truncated, "glb")
    assert "truncated" in str(info.value) and "BIN chunk" in str(info.value)


# ------------------------------------------------------------------------------------ PLY / OFF

PLY_HEAD = ("ply\nformat ascii 1.0\nelement vertex {nv}\nproperty float x\nproperty float y\n"
            "property float z\n")


def test_ply_vertex_colours_are_corner_colours():
    ply = (PLY_HEAD.format(nv=3) + "property uchar red\nproperty uchar green\nproperty uchar blue\n"
           "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
           "0 0 0 255 0 0\n1 0 0 0 128 0\n0 1 0 10 20 30\n3 0 1 2\n")
    mesh = load_mesh(ply.encode(), "ply")
    assert mesh.materials.names == ["colors"] and mesh.materials.parts[0].diffuse_color == (1.0, 1.0, 1.0)
    corners = mesh.vertices[mesh.faces[0]] * mesh.radius + mesh.center
    expected = {(0, 0): (255, 0, 0), (1, 0): (0, 128, 0), (0, 1): (10, 20, 30)}
    for corner, color in zip(corners, mesh.materials.corner_colors[0], strict=True):
        want = [srgb(c) for c in expected[(round(corner[0]), round(corner[1]))]]
        assert_allclose(color, want, atol=1e-6)


def test_ply_face_colours_follow_triangulated_polygons():
    ply = (PLY_HEAD.format(nv=7) + "element face 2\nproperty list uchar int vertex_indices\n"
           "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
           "-2 0 0\n-1 0 0\n-1 1 0\n-2 1 0\n1 0 0\n2 0 0\n2 1 0\n"
           "4 0 1 2 3 200 0 0\n3 4 5 6 0 0 200\n")
    mesh = load_mesh(ply.encode(), "ply")
    assert mesh.triangle_count == 3
    colors = mesh.materials.corner_colors
    centroids = (mesh.vertices[mesh.faces].mean(axis=1))[:, 0]
    for x, color in zip(centroids, colors, strict=True):
        want = [srgb(200), 0, 0] if x < 0 else [0, 0, srgb(200)]
        assert_allclose(color, [want] * 3, atol=1e-6)


def test_off_vertex_and_face_colours():
    coff = "COFF\n3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 255 255\n3 0 1 2\n"
    mesh = load_mesh(coff.encode(), "off")
    assert_allclose(sorted(map(tuple, mesh.materials.corner_colors[0])), [(0, 0, 1), (0, 1, 0), (1, 0, 0)])
    faces = ("OFF\n7 2 0\n-2 0 0\n-1 0 0\n-1 1 0\n-2 1 0\n1 0 0\n2 0 0\n2 1 0\n"
             "4 0 1 2 3 0.5 0.5 0.5 1\n3 4 5 6 1.0 0 0\n")
    mesh = load_mesh(faces.encode(), "off")
    assert mesh.triangle_count == 3
    xs = mesh.vertices[mesh.faces].mean(axis=1)[:, 0]
    for x, color in zip(xs, mesh.materials.corner_colors, strict=True):
        assert_allclose(color, [[srgb(127.5)] * 3] * 3 if x < 0 else [[1, 0, 0]] * 3, atol=1e-6)


# ------------------------------------------------------------------------------------ STL


def stl(triangles: list, attributes: list[int], header: bytes = b"") -> bytes:
    out = header.ljust(80, b"\0")[:80] + struct.pack("<I", len(triangles))
    for tri, attribute in zip(triangles, attributes, strict=True):
        out += struct.pack("<3f", 0, 0, 1) + b"".join(struct.pack("<3f", *v) for v in tri)
        out += struct.pack("<H", attribute)
    return out


def test_binary_stl_viscam_colours():
    red = 0x8000 | (31 << 10)  # valid, red 31, green 0, blue 0
    teal = 0x8000 | (15 << 5) | 31
    data = stl([LEFT, RIGHT, [(0, 5, 0), (1, 5, 0), (0, 6, 0)]], [red, teal, 0])
    mesh = load_mesh(data, "stl")
    assert mesh.materials.names == ["colors", "scene"]
    assert_array_equal(mesh.materials.face_parts, [0, 0, 1])
    c = mesh.materials.corner_colors
    assert_allclose(c[0], [[1, 0, 0]] * 3)
    assert_allclose(c[1], [[0, srgb(15 / 31 * 255), 1]] * 3, atol=1e-6)
    assert_allclose(c[2], np.ones((3, 3)))
    assert mesh.content_hash == content_digest(data)


def test_binary_stl_magics_colours_use_the_opposite_order():
    header = b"COLOR=" + bytes([0, 0, 255, 255]) + b",MATERIAL=" + bytes(12)
    own_red = 31  # bit 15 clear: the facet's own colour, red in bits 0-4
    data = stl([LEFT, RIGHT], [own_red, 0x8000], header)
    mesh = load_mesh(data, "stl")
    assert mesh.materials.names == ["colors"]
    assert_allclose(mesh.materials.corner_colors[0], [[1, 0, 0]] * 3)
    assert_allclose(mesh.materials.corner_colors[1], [[0, 0, 1]] * 3)  # the header's colour
    assert any("MATERIAL=" in note for note in mesh.notes)


# ------------------------------------------------------------------------------------ 3MF

CORE = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"


def two_object_3mf() -> bytes:
    def obj(oid: int, pts: list[tuple[float, float, float]], pindex: int) -> str:
        vs = "".join(f'<vertex x="{x}" y="{y}" z="{z}"/>' for x, y, z in pts)
        return (f'<object id="{oid}" type="model" pid="1" pindex="{pindex}"><mesh><vertices>{vs}</vertices>'
                '<triangles><triangle v1="0" v2="1" v3="2"/></triangles></mesh></object>')
    model = (f'<?xml version="1.0" encoding="UTF-8"?><model unit="millimeter" xmlns="{CORE}"><resources>'
             '<basematerials id="1"><base name="orange" displaycolor="#FF8000"/>'
             '<base name="grey" displaycolor="#808080FF"/></basematerials>'
             f'{obj(2, LEFT, 0)}{obj(3, RIGHT, 1)}</resources>'
             '<build><item objectid="2"/><item objectid="3"/></build></model>')
    return _package(model)


def _package(model: str) -> bytes:
    rels = ('<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.openxmlformats.org/'
            'package/2006/relationships"><Relationship Target="/3D/3dmodel.model" Id="rel0" Type="http://'
            'schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>')
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("_rels/.rels", rels)
        z.writestr("3D/3dmodel.model", model)
    return buf.getvalue()


def test_3mf_two_coloured_objects(tmp_path):
    data = two_object_3mf()
    (tmp_path / "pair.3mf").write_bytes(data)
    for mesh in (load_mesh(data), load_mesh(tmp_path / "pair.3mf")):  # sniffed, and by extension
        assert side_parts(mesh) == {"left": {"orange"}, "right": {"grey"}}
        assert_allclose(by_name(mesh)["orange"].diffuse_color, (1.0, srgb(0x80), 0.0))
        assert_allclose(by_name(mesh)["grey"].diffuse_color, [srgb(0x80)] * 3)
        assert mesh.content_hash == content_digest(data)


# ------------------------------------------------------------------------------------ none


def plain_3mf(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """A 3MF package of one object without materials (trimesh's 3MF export needs networkx)."""
    vs = "".join(f'<vertex x="{x}" y="{y}" z="{z}"/>' for x, y, z in vertices)
    ts = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}"/>' for a, b, c in faces)
    model = (f'<?xml version="1.0" encoding="UTF-8"?><model unit="millimeter" xmlns="{CORE}"><resources>'
             f'<object id="1" type="model"><mesh><vertices>{vs}</vertices><triangles>{ts}</triangles>'
             '</mesh></object></resources><build><item objectid="1"/></build></model>')
    return _package(model)


def plain_files() -> dict[str, bytes]:
    box = trimesh.creation.box()
    out = {kind: box.export(file_type=kind) for kind in ("stl", "obj", "ply", "off", "glb")}
    out["3mf"] = plain_3mf(box.vertices, box.faces)
    return {k: v.encode() if isinstance(v, str) else v for k, v in out.items()}


@pytest.mark.parametrize("kind", ["stl", "obj", "ply", "off", "glb", "3mf"])
def test_a_mesh_without_materials_has_none_and_keeps_its_hash(kind, tmp_path):
    data = plain_files()[kind]
    path = tmp_path / f"box.{kind}"
    path.write_bytes(data)
    for mesh in (load_mesh(data, kind), load_mesh(path)):
        assert mesh.materials is None
        assert mesh.content_hash == content_digest(data)
        assert mesh.triangle_count == 12


def test_duplicate_part_names_are_made_unique():
    document, binary = two_primitive_gltf()
    document["materials"][1]["name"] = "red"
    assert load_mesh(glb(document, binary), "glb").materials.names == ["red", "red (2)"]


def test_materials_survive_vertex_merging():
    # two parts share an edge: positions merge, each face keeps its part
    data = stl([[(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(1, 0, 0), (1, 1, 0), (0, 1, 0)]],
               [0x8000 | (31 << 10), 0x8000 | 31])
    mesh = load_mesh(data, "stl")
    assert len(mesh.vertices) == 4
    assert_allclose(mesh.materials.corner_colors[:, 0], [[1, 0, 0], [0, 0, 1]])


def test_path_names_the_file_whose_parts_are_read(tmp_path: Path):
    (tmp_path / "two.obj").write_text(TWO_OBJ)
    (tmp_path / "two.mtl").write_text(TWO_MTL)
    assert load_mesh(tmp_path / "two.obj").name == "two"


def coloured_files() -> dict[str, bytes]:
    document, binary = two_primitive_gltf(colors=True)
    embedded = {**document, "buffers": [{"byteLength": len(binary),
                                         "uri": "data:;base64," + base64.b64encode(binary).decode()}]}
    ply = (PLY_HEAD.format(nv=4) + "element face 1\nproperty list uchar int vertex_indices\n"
           "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
           "0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3 200 0 0\n")
    off = b"COFF\n3 1 0\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n0 1 0 0 0 9 255\n3 0 1 2\n"
    return {"glb": glb(document, binary), "gltf": json.dumps(embedded).encode(), "ply": ply.encode(),
            "off": off, "stl": stl([LEFT, RIGHT], [0x8000 | 31, 5], b"COLOR=abcd"), "3mf": two_object_3mf(),
            "obj": TWO_OBJ.encode()}


def test_damaged_coloured_files_only_raise_mesh_errors():
    rng = random.Random(14)
    files = coloured_files()
    for kind, data in files.items():
        assert load_mesh(data, kind, siblings={"two.mtl": TWO_MTL.encode()} if kind == "obj" else None)
    for _ in range(400):
        kind = rng.choice(sorted(files))
        data = bytearray(files[kind])
        for _ in range(rng.randint(1, 4)):
            at = rng.randrange(len(data))
            data[at : at + rng.randint(0, 3)] = rng.choice([b"-1", b"9", b"nan", b"\xff", b"{", b"", b"1e9"])
        mtl = bytearray(TWO_MTL.encode())
        mtl[rng.randrange(len(mtl))] = rng.randrange(256)
        try:
            load_mesh(bytes(data), kind, siblings={"two.mtl": bytes(mtl)} if kind == "obj" else None)
        except MeshError as exc:
            assert 400 <= exc.status < 500 and str(exc)


@pytest.mark.parametrize("odd", ["\x80", "\u00e9"])
def test_a_data_uri_that_is_not_base64_is_a_mesh_error(odd: str):
    """Found by tests/service/test_fuzz.py: a non-ASCII character in a data URI raised a plain
    ValueError (a 500 over HTTP) instead of naming the buffer."""
    document, binary = two_primitive_gltf()
    encoded = base64.b64encode(binary).decode()
    broken = {**document, "buffers": [{"byteLength": len(binary), "uri": f"data:;base64,{odd}{encoded}"}]}
    with pytest.raises(MeshError, match="glTF buffer 0 has a data URI that is not valid base64") as info:
        load_mesh(json.dumps(broken).encode(), "gltf")
    assert info.value.status == 422


# ------------------------------------------------------------------- names with control characters

CONTROL_OBJ = (b"mtllib m.mtl\nv -2 0 0\nv -1 0 0\nv -2 1 0\nv 1 0 0\nv 2 0 0\nv 2 1 0\n"
               b"usemtl red\rmap_Kd tex.png\nf 1 2 3\nusemtl blue\nf 4 5 6\n")
CONTROL_MTL = b"newmtl red\nKd 1 0 0\nnewmtl blue\nKd 0 0 1\n"


def test_a_usemtl_name_with_a_control_character_is_refused_and_nothing_is_opened(monkeypatch):
    # trimesh's MTL reader splits lines at a lone CR: the name used to reach it as "newmtl red" and
    # "map_Kd tex.png", and the stand-in MTL was handed to PIL.Image.open as that texture
    import PIL.Image

    opened: list[object] = []
    monkeypatch.setattr(PIL.Image, "open", lambda *args, **kwargs: opened.append(args) or None)
    mesh = load_mesh(CONTROL_OBJ, "obj", siblings={"m.mtl": CONTROL_MTL})
    assert opened == []
    assert side_parts(mesh) == {"left": {"scene"}, "right": {"blue"}}  # its faces: the scene's material
    assert by_name(mesh)["blue"].diffuse_color == (0.0, 0.0, 1.0)
    note = "the OBJ's material name 'red\\rmap_Kd tex.png' contains control characters: not read"
    assert note in mesh.notes


@pytest.mark.parametrize("control", ["\r", "\0", "\x1b", "\x85", "\u2028", "\x0b"])
def test_mtl_lines_with_control_characters_are_not_read(control):
    mtl = f"newmtl red\nKd 1 0 0\r\nmap_Kd a{control}b.png\nnewmtl gr{control}een\nKd 0 1 0\n".encode()
    obj = CONTROL_OBJ.replace(b"red\rmap_Kd tex.png", b"red")
    mesh = load_mesh(obj, "obj", siblings={"m.mtl": mtl})
    parts = by_name(mesh)
    assert parts["red"].diffuse_color == (1.0, 0.0, 0.0)  # the CR LF line is read; green's Kd is not red's
    assert "textures are not sampled" not in mesh.notes  # the texture line is not read at all
    assert any(note.startswith("2 line(s) of the MTL contain control characters") for note in mesh.notes)


def test_an_mtllib_name_with_a_control_character_is_refused_with_a_note(tmp_path):
    obj = CONTROL_OBJ.replace(b"mtllib m.mtl\n", b"mtllib m.mtl\rmap_Kd tex.png\n")
    (tmp_path / "m.obj").write_bytes(obj)
    (tmp_path / "m.mtl").write_bytes(CONTROL_MTL)
    for mesh in (load_mesh(tmp_path / "m.obj"), load_mesh(obj, "obj", siblings={"m.mtl": CONTROL_MTL})):
        assert mesh.materials is None
        assert any("'m.mtl\\rmap_Kd tex.png' is not read" in note and "control characters" in note
                   for note in mesh.notes), mesh.notes


def test_mtllib_lines_are_found_in_one_pass_however_long_a_line():
    # the path loader looks for mtllib lines before the precheck refuses a 20 MB face line: a regular
    # expression anchored at line starts tried every byte (0.13 s); bytes.find passes at C speed.
    # Calibrated in the same run against bytes.count over the same data (the best of 3 each).
    from app.mesh.references import mtllib_names

    lines = b"mtllib a.mtl b.mtl\r\n  mtllib\tc.mtl\n#mtllib d\nf 1 mtllib e\nxmtllib f\nmtllib"
    assert mtllib_names(lines) == ["a.mtl", "b.mtl", "c.mtl"]
    line = b"v 0 0 0\nf 1 2 3" + b" 3 mtllib" * 2_000_000 + b"\n"  # 20 MB, the keyword 2e6 times mid-line

    def best(run) -> float:
        times = []
        for _ in range(3):
            start = time.process_time()
            run()
            times.append(time.process_time() - start)
        return min(times)

    scan, count = best(lambda: mtllib_names(line)), best(lambda: line.count(b"\nf "))
    print(f"\nmtllib scan {scan * 1000:.1f} ms, bytes.count {count * 1000:.1f} ms")
    assert scan < 4 * count + 0.005  # measured 0.1x-0.8x; the regular expression took 7x
