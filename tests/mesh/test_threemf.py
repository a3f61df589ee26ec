"""Tests for app.mesh.threemf: 3MF geometry, transforms, components, materials, and hostile packages.

Every file is written here (zipfile + XML strings), so each test shows exactly what it reads.
"""

from __future__ import annotations

import io
import struct
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from app.common.errors import MeshError
from app.mesh import threemf_package
from app.mesh.archive import SafeZip
from app.mesh.parsed import FileMaterial
from app.mesh.sandbox import guard
from app.mesh.threemf import read_3mf
from app.mesh.threemf_reader import MAX_DEPTH, MAX_OTHER_ELEMENTS
from app.settings import ARCHIVE_MAX_ENTRIES as MAX_ENTRIES

CORE = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"
MAT = "http://schemas.microsoft.com/3dmanufacturing/material/2015/02"
PROD = "http://schemas.microsoft.com/3dmanufacturing/production/2015/06"
RELS = ('<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.openxmlformats.org/'
        'package/2006/relationships"><Relationship Target="{target}" Id="rel0" Type="http://schemas.'
        'microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>')
CONTENT_TYPES = ('<?xml version="1.0" encoding="UTF-8"?><Types xmlns="http://schemas.openxmlformats.org/'
                 'package/2006/content-types"><Default Extension="rels" ContentType="application/'
                 'vnd.openxmlformats-package.relationships+xml"/><Default Extension="model" ContentType='
                 '"application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/></Types>')
LIMIT = 100_000

# a tetrahedron with outward (counter-clockwise) faces: signed volume +1/6
TETRA_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
TETRA_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def model(resources: str, build: str, head: str = "", attrs: str = "") -> str:
    return (f'<?xml version="1.0" encoding="UTF-8"?>{head}<model unit="millimeter" xmlns="{CORE}" '
            f'xmlns:m="{MAT}" xmlns:p="{PROD}" {attrs}><resources>{resources}</resources>'
            f'<build>{build}</build></model>')


def mesh_object(oid: int, attrs: str = "", tri_attrs: dict[int, str] | None = None,
                vertices: np.ndarray = TETRA_V, faces: np.ndarray = TETRA_F) -> str:
    vs = "".join(f'<vertex x="{x!r}" y="{y!r}" z="{z!r}"/>' for x, y, z in vertices.tolist())
    ts = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}" {(tri_attrs or {}).get(i, "")}/>'
                 for i, (a, b, c) in enumerate(faces.tolist()))
    return (f'<object id="{oid}" type="model" {attrs}><mesh><vertices>{vs}</vertices>'
            f'<triangles>{ts}</triangles></mesh></object>')


def package(model_xml: str | bytes, *, target: str = "/3D/3dmodel.model", name: str = "3D/3dmodel.model",
            rels: str | None = None, extra: dict[str, bytes] | None = None) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("[Content_Types].xml", CONTENT_TYPES)
        z.writestr("_rels/.rels", RELS.format(target=target) if rels is None else rels)
        z.writestr(name, model_xml)
        for entry, content in (extra or {}).items():
            z.writestr(entry, content)
    return buf.getvalue()


def signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6.0)


def srgb_to_linear(byte: int) -> float:
    c = byte / 255.0
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def refused(data: bytes, max_triangles: int = LIMIT) -> MeshError:
    with pytest.raises(MeshError) as info:
        read_3mf(data, max_triangles)
    assert 400 <= info.value.status < 500
    return info.value


# --------------------------------------------------------------------------------------- geometry


def test_plain_tetrahedron_reads_as_written():
    mesh = read_3mf(package(model(mesh_object(1), '<item objectid="1"/>')), LIMIT)
    assert_allclose(mesh.vertices, TETRA_V)
    assert_array_equal(mesh.faces, TETRA_F)
    assert mesh.parts == () and mesh.face_parts is None and mesh.corner_colors is None
    assert mesh.notes == []


def test_start_part_is_found_through_rels_and_by_the_default_name():
    xml = model(mesh_object(1), '<item objectid="1"/>')
    elsewhere = read_3mf(package(xml, target="/3D/other%20name.model", name="3D/Other Name.model"), LIMIT)
    assert len(elsewhere.faces) == 4
    no_rels = io.BytesIO()
    with zipfile.ZipFile(no_rels, "w") as z:
        z.writestr("3D/3dmodel.model", xml)
    assert len(read_3mf(no_rels.getvalue(), LIMIT).faces) == 4
    assert "not in the package" in refused(package(xml, target="/3D/missing.model")).message


def test_build_item_translation_rotation_and_mirror():
    rotation = "0 1 0 -1 0 0 0 0 1 0 0 0"  # rows of M: (1,0,0) -> (0,1,0), (0,1,0) -> (-1,0,0)
    items = ('<item objectid="1" transform="1 0 0 0 1 0 0 0 1 10 20 30"/>'
             f'<item objectid="1" transform="{rotation}"/>'
             '<item objectid="1" transform="-1 0 0 0 1 0 0 0 1 0 0 0"/>'
             '<item objectid="1" transform="0 1 0 -1 0 0 0 0 2 5 6 7"/>')
    mesh = read_3mf(package(model(mesh_object(1), items)), LIMIT)
    v, f = mesh.vertices, mesh.faces
    assert v.shape == (16, 3) and f.shape == (16, 3)
    assert_allclose(v[0:4], TETRA_V + [10, 20, 30])
    # by hand: [x y z 1] M = (-y, x, z) for the rotation
    assert_allclose(v[4:8], [[0, 0, 0], [0, 1, 0], [-1, 0, 0], [0, 0, 1]])
    assert_allclose(v[8:12], [[0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, 1]])
    assert_allclose(v[12:16], [[5, 6, 7], [5, 7, 7], [4, 6, 7], [5, 6, 9]])
    assert_array_equal(f[0:4], TETRA_F)
    assert_array_equal(f[4:8], TETRA_F + 4)
    assert_array_equal(f[8:12], TETRA_F[:, [0, 2, 1]] + 8)  # the mirror flips the winding ...
    for k in range(4):  # ... so every instance keeps a positive volume
        assert signed_volume(v, f[4 * k : 4 * k + 4]) > 0


def test_components_nest_with_the_component_transform_first():
    resources = (mesh_object(1)
                 + '<object id="10" type="model"><components>'
                   '<component objectid="1" transform="1 0 0 0 1 0 0 0 1 5 0 0"/><component objectid="1"/>'
                   '</components></object>'
                 + '<object id="11" type="model"><components>'
                   '<component objectid="10" transform="2 0 0 0 2 0 0 0 2 0 0 0"/></components></object>')
    mesh = read_3mf(package(model(resources, '<item objectid="11" transform="1 0 0 0 1 0 0 0 1 0 0 1"/>'
                                             '<item objectid="10"/>')), LIMIT)
    v = mesh.vertices
    assert v.shape == (16, 3) and mesh.faces.shape == (16, 3)
    assert_allclose(v[0:4], 2 * (TETRA_V + [5, 0, 0]) + [0, 0, 1])
    assert_allclose(v[4:8], 2 * TETRA_V + [0, 0, 1])
    assert_allclose(v[8:12], TETRA_V + [5, 0, 0])
    assert_allclose(v[12:16], TETRA_V)


def test_geometry_matches_trimesh():
    pytest.importorskip("lxml")
    pytest.importorskip("networkx")
    import trimesh

    rng = np.random.default_rng(7)
    vertices = rng.normal(size=(30, 3))
    faces = np.array([[i, (i + 1) % 30, (i + 7) % 30] for i in range(30)])
    resources = (mesh_object(1) + mesh_object(2, vertices=vertices, faces=faces)
                 + '<object id="3" type="model"><components><component objectid="2" '
                   'transform="0 0 1 0 1 0 -1 0 0 1 2 3"/></components></object>')
    items = ('<item objectid="1" transform="0.5 0 0 0 0.5 0 0 0 0.5 -1 0 2"/>'
             '<item objectid="1" transform="-0.5 0 0 0 0.5 0 0 0 0.5 -1 0 2"/>'
             '<item objectid="2" transform="0.36 0.48 -0.8 -0.8 0.6 0 0.48 0.64 0.6 4 5 6"/>'
             '<item objectid="3" transform="1 0 0 0 1 0 0 0 1 0 0 9"/>')
    data = package(model(resources, items))
    ours = read_3mf(data, LIMIT)
    theirs = trimesh.load(io.BytesIO(data), file_type="3mf").to_mesh()
    assert len(ours.faces) == len(theirs.faces) == 4 + 4 + 30 + 30

    def triangles(v: np.ndarray, f: np.ndarray) -> np.ndarray:
        """Each triangle's corners, rotated (winding kept) to start at its smallest, then sorted."""
        t = np.round(v[f], 9)
        start = [min(range(3), key=lambda k, row=row: tuple(row[k])) for row in t]
        rolled = [np.roll(row, -s, axis=0) for row, s in zip(t, start, strict=True)]
        flat = np.stack(rolled).reshape(len(t), 9)
        return flat[np.lexsort(flat.T[::-1])]

    assert_allclose(triangles(ours.vertices, ours.faces), triangles(theirs.vertices, theirs.faces), atol=1e-8)


# -------------------------------------------------------------------------------------- materials


def test_two_objects_with_two_base_materials():
    resources = ('<basematerials id="1"><base name="Red" displaycolor="#FF0000"/>'
                 '<base name="Blue" displaycolor="#0000FFFF"/><base name="Grey" displaycolor="#808080"/>'
                 '</basematerials>'
                 + mesh_object(2, 'pid="1" pindex="0"', {3: 'pid="1" p1="2"'})
                 + mesh_object(3, 'pid="1" pindex="1"'))
    mesh = read_3mf(package(model(resources, '<item objectid="2"/><item objectid="3"/>')), LIMIT)
    grey = srgb_to_linear(0x80)
    assert abs(grey - 0.2158605) < 1e-6
    assert mesh.parts == (FileMaterial("Red", (1.0, 0.0, 0.0)), FileMaterial("Grey", (grey, grey, grey)),
                          FileMaterial("Blue", (0.0, 0.0, 1.0)))
    assert mesh.face_parts is not None and mesh.face_parts.dtype == np.int32
    assert_array_equal(mesh.face_parts, [0, 0, 0, 1, 2, 2, 2, 2])
    assert mesh.corner_colors is None and mesh.notes == []


def test_colour_group_gives_corner_colours():
    resources = ('<m:colorgroup id="5"><m:color color="#FF0000"/><m:color color="#00ff00"/>'
                 '<m:color color="#0000FF"/><m:color color="#808080FF"/></m:colorgroup>'
                 + mesh_object(2, 'pid="5" pindex="3"', {0: 'p1="0" p2="1" p3="2"', 1: 'pid="5" p1="1"'}))
    mesh = read_3mf(package(model(resources, '<item objectid="2"/>')), LIMIT)
    g = srgb_to_linear(0x80)
    assert mesh.parts == (FileMaterial("colors", (1.0, 1.0, 1.0)),)
    assert_array_equal(mesh.face_parts, [0, 0, 0, 0])
    corners = mesh.corner_colors
    assert corners is not None and corners.shape == (4, 3, 3) and corners.dtype == np.float32
    assert_allclose(corners[0], np.eye(3))
    assert_allclose(corners[1], [[0, 1, 0]] * 3)
    assert_allclose(corners[2:], np.full((2, 3, 3), g), rtol=1e-6)


def test_mirrored_instance_keeps_corner_colours_on_their_vertices():
    resources = ('<m:colorgroup id="5"><m:color color="#FF0000"/><m:color color="#00FF00"/>'
                 '<m:color color="#0000FF"/></m:colorgroup>'
                 + mesh_object(2, 'pid="5" pindex="0"', {0: 'p1="0" p2="1" p3="2"'}))
    mesh = read_3mf(package(model(resources, '<item objectid="2" transform="-1 0 0 0 1 0 0 0 1 0 0 0"/>')),
                    LIMIT)
    assert mesh.corner_colors is not None
    assert_array_equal(mesh.faces[0], [0, 1, 2])  # written 0 2 1, flipped
    assert_allclose(mesh.corner_colors[0], [[1, 0, 0], [0, 0, 1], [0, 1, 0]])  # vertex 0 red, 2 green


def test_triangles_without_material_get_the_scene_part_and_alpha_is_noted():
    resources = ('<basematerials id="1"><base name="Red" displaycolor="#FF000080"/></basematerials>'
                 + mesh_object(2, 'pid="1" pindex="0"') + mesh_object(3))
    mesh = read_3mf(package(model(resources, '<item objectid="3"/><item objectid="2"/>')), LIMIT)
    assert mesh.parts == (FileMaterial("scene"), FileMaterial("Red", (1.0, 0.0, 0.0)))
    assert all(value is None for key, value in vars(mesh.parts[0]).items() if key != "name")
    assert_array_equal(mesh.face_parts, [0] * 4 + [1] * 4)
    assert mesh.notes == ["alpha is ignored"]


def test_unused_materials_mean_no_parts():
    resources = '<basematerials id="1"><base name="Red" displaycolor="#FF0000"/></basematerials>'
    mesh = read_3mf(package(model(resources + mesh_object(2), '<item objectid="2"/>')), LIMIT)
    assert mesh.parts == () and mesh.face_parts is None and mesh.corner_colors is None


def test_texture_triangles_take_their_objects_colour_and_are_noted():
    resources = ('<basematerials id="1"><base name="Red" displaycolor="#FF0000"/></basematerials>'
                 '<m:texture2d id="8" path="/3D/Texture/t.png" contenttype="image/png"/>'
                 '<m:texture2dgroup id="7" texid="8"><m:tex2coord u="0" v="0"/><m:tex2coord u="1" v="0"/>'
                 '<m:tex2coord u="0" v="1"/></m:texture2dgroup>'
                 + mesh_object(2, 'pid="1" pindex="0"', {i: 'pid="7" p1="0" p2="1" p3="2"' for i in range(4)})
                 + mesh_object(3, 'pid="7" pindex="0"'))
    mesh = read_3mf(package(model(resources, '<item objectid="2"/><item objectid="3"/>')), LIMIT)
    assert mesh.parts == (FileMaterial("Red", (1.0, 0.0, 0.0)), FileMaterial("scene"))
    assert_array_equal(mesh.face_parts, [0] * 4 + [1] * 4)
    assert mesh.notes == ["textures are not sampled"]


# ------------------------------------------------------------------------------- malformed content


@pytest.mark.parametrize("resources, build, words", [
    (mesh_object(1).replace('v3="1"', 'v3="99"', 1), '<item objectid="1"/>', "refers to vertex 99"),
    (mesh_object(1).replace('x="1.0"', 'x="nan"'), '<item objectid="1"/>', "not a finite number: 'nan'"),
    (mesh_object(1).replace('x="1.0"', 'x="1e999"'), '<item objectid="1"/>', "not a finite number"),
    (mesh_object(1).replace('x="1.0"', 'x="one"'), '<item objectid="1"/>', "not a finite number: 'one'"),
    (mesh_object(1).replace('v1="1"', 'v1="1.5"'), '<item objectid="1"/>', "vertex index is not an integer"),
    (mesh_object(1).replace(' z="1.0"', ""), '<item objectid="1"/>', "lacks its required 'z' attribute"),
    (mesh_object(1), '<item objectid="99"/>', "object id 99"),
    (mesh_object(1), '<item/>', "lacks its required 'objectid'"),
    (mesh_object(1), '<item objectid="1" transform="1 0 0 0 1 0 0 0 1"/>', "12 finite numbers"),
    (mesh_object(1), '<item objectid="1" transform="1 0 0 0 1 0 0 0 1 0 0 inf"/>', "12 finite numbers"),
    ('<object id="10"><components><component objectid="11"/></components></object>'
     '<object id="11"><components><component objectid="10"/></components></object>',
     '<item objectid="10"/>', "cycle"),
    (mesh_object(1, 'pid="4"'), '<item objectid="1"/>', "property group id 4"),
    ('<basematerials id="4"><base name="A" displaycolor="#FFFFFF"/></basematerials>'
     + mesh_object(1, 'pid="4" pindex="3"'), '<item objectid="1"/>', "entry 3 of property group id 4"),
    ('<basematerials id="4"><base name="A" displaycolor="red"/></basematerials>', "",
     "#RRGGBB or #RRGGBBAA, not 'red'"),
    (mesh_object(1) + mesh_object(1), '<item objectid="1"/>', "resource id 1 twice"),
    (mesh_object(1).replace('type="model"', 'type="gizmo"'), '<item objectid="1"/>', "type 'gizmo'"),
    (mesh_object(1), '<item objectid="1" p:path="/3D/other.model"/>', "production extension"),
    (mesh_object(1), "", "places no triangles"),
])
def test_bad_content_is_a_422_naming_the_problem(resources, build, words):
    error = refused(package(model(resources, build)))
    assert error.status == 422
    assert words in error.message


def test_an_object_path_to_the_root_part_itself_is_fine():
    xml = model(mesh_object(1), '<item objectid="1" p:path="/3D/3dmodel.model"/>')
    assert len(read_3mf(package(xml), LIMIT).faces) == 4


def test_root_must_be_a_core_model_in_a_known_encoding():
    assert "not a 3MF core <model>" in refused(package(f'<model xmlns="{CORE}x"/>')).message
    xml = model(mesh_object(1), '<item objectid="1"/>')
    assert "unsupported encoding" in refused(package(xml.replace("UTF-8", "UTF-88"))).message
    assert len(read_3mf(package(xml.replace("UTF-8", "UTF-16").encode("utf-16")), LIMIT).faces) == 4
    assert "not well-formed" in refused(package(model(mesh_object(1), "")[:-10])).message


def test_component_depth_and_fan_out_are_bounded_without_expanding():
    chain = mesh_object(1) + "".join(
        f'<object id="{i}"><components><component objectid="{i - 1}"/></components></object>'
        for i in range(2, MAX_DEPTH + 3))
    assert "nest more than" in refused(package(model(chain, f'<item objectid="{MAX_DEPTH + 2}"/>'))).message
    long_chain = mesh_object(1) + "".join(  # deeper than Python's recursion limit
        f'<object id="{i}"><components><component objectid="{i + 1}"/></components></object>'
        for i in range(2, 5000))
    long_chain += '<object id="5000"><components><component objectid="1"/></components></object>'
    assert "nest more than" in refused(package(model(long_chain, '<item objectid="2"/>'))).message
    empty_fan = '<object id="1"><components/></object>' + "".join(  # 2^30 empty placements
        f'<object id="{i}"><components><component objectid="{i - 1}"/><component objectid="{i - 1}"/>'
        '</components></object>' for i in range(2, 32))
    error = refused(package(model(empty_fan, '<item objectid="31"/>')))
    assert error.status == 413 and "objects (components included)" in error.message
    fan = mesh_object(1) + "".join(  # 2^30 tetrahedra if expanded
        f'<object id="{i}"><components><component objectid="{i - 1}"/><component objectid="{i - 1}"/>'
        '</components></object>' for i in range(2, 32))
    error = refused(package(model(fan, '<item objectid="31"/>')))
    assert error.status == 413 and f"places {4 * 2**30} triangles" in error.message


def test_too_many_triangles_is_a_413_and_parsing_stops_at_the_limit():
    error = refused(package(model(mesh_object(1), '<item objectid="1"/>')), max_triangles=3)
    assert error.status == 413 and "more than 3 triangles" in error.message
    error = refused(package(model(mesh_object(1), '<item objectid="1"/><item objectid="1"/>')), 6)
    assert error.status == 413 and "places 8 triangles" in error.message
    # the limit is met before the broken end of the file: the parse stopped there
    faces = np.tile(TETRA_F, (50, 1))
    broken = model(mesh_object(1, faces=faces), "").replace("</triangles>", "<triangle v1=</triangles>")
    error = refused(package(broken), max_triangles=100)
    assert error.status == 413


def test_elements_besides_geometry_are_bounded():
    junk = "".join(f"<x{i}/>" for i in range(MAX_OTHER_ELEMENTS + 4 * 10 + 1))
    error = refused(package(model(mesh_object(1).replace("<vertices>", f"<vertices>{junk}"), "")), 10)
    assert error.status == 413 and "besides vertices and triangles" in error.message


# ----------------------------------------------------------------------------------- hostile files

BILLION_LAUGHS = ('<!DOCTYPE model [<!ENTITY lol0 "lol">'
                  + "".join(f'<!ENTITY lol{i} "{f"&lol{i - 1};" * 10}">' for i in range(1, 10)) + "]>")


def test_billion_laughs_is_refused():
    xml = model('<object id="1" name="&lol9;"/>', "", head=BILLION_LAUGHS)
    error = refused(package(xml))
    assert error.status == 422 and "DTD" in error.message


@pytest.mark.parametrize("doctype, use", [
    ('<!DOCTYPE model [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>', "&xxe;"),
    ('<!DOCTYPE model [<!ENTITY % pe SYSTEM "/etc/passwd"> %pe;]>', "x"),
    ('<!DOCTYPE model SYSTEM "/etc/passwd">', "x"),
    ("<!DOCTYPE model>", "x"),
])
def test_external_entities_and_dtds_are_refused_without_opening_anything(doctype, use):
    xml = model(mesh_object(1) + f'<basematerials id="9"><base name="{use}" displaycolor="#FFFFFF"/>'
                '</basematerials>', '<item objectid="1"/>', head=doctype)
    with guard(enforce=False) as watch:
        error = refused(package(xml))
        rels_error = refused(package(model(mesh_object(1), '<item objectid="1"/>'),
                                     rels=RELS.format(target="/3D/3dmodel.model").replace(
                                         "?><", f"?>{doctype.replace('model', 'Relationships', 1)}<")))
    assert watch.violations == []
    assert "DTD" in error.message and "DTD" in rels_error.message
    with guard(enforce=False) as control:  # the audit hook does see an open of /etc/passwd
        open("/etc/passwd", "rb").close()
    assert [event for event, _ in control.violations] == ["open"]


def test_zip_bomb_runs_of_zeros_are_refused_before_inflating():
    zeros = b"<" + bytes(64 << 20)
    for extra in ({}, {"Metadata/pad.bin": zeros}):
        body = zeros if not extra else model(mesh_object(1), '<item objectid="1"/>').encode()
        error = refused(package(body, extra=extra))
        assert error.status == 413 and "zip bomb" in error.message


def test_declared_sizes_over_the_bounds_are_refused():
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        z.writestr("3D/3dmodel.model", b" " * (20 << 20))
    error = refused(buf.getvalue(), max_triangles=1000)  # 16 MiB + 512 bytes a triangle
    assert error.status == 413 and "bytes of XML" in error.message


def _patch_central(data: bytes, offset: int, fmt: str, value: int,
                   name: bytes = b"3D/3dmodel.model") -> bytes:
    """Overwrite one field of the central-directory entry for ``name``."""
    at = data.index(b"PK\x01\x02")
    while data[at + 46 : at + 46 + len(name)] != name:
        at = data.index(b"PK\x01\x02", at + 4)
    return data[: at + offset] + struct.pack(fmt, value) + data[at + offset + struct.calcsize(fmt) :]


def test_lying_zip_headers_are_refused():
    good = package(model(mesh_object(1), '<item objectid="1"/>') + " " * 100_000)
    # inflates to far more than it claims: zipfile stops at the claimed 1000 bytes and fails the CRC
    error = refused(_patch_central(good, 24, "<I", 1000))
    assert error.status == 422 and "damaged" in error.message and "CRC" in error.message
    larger = _patch_central(good, 24, "<I", 0xFFFFFFF0)  # claims 4 GiB
    assert refused(larger).status == 413
    encrypted = _patch_central(good, 8, "<H", 0x1)
    assert "encrypted" in refused(encrypted).message


def test_a_part_is_read_with_a_cap_whatever_its_header_says():
    data = package(model(mesh_object(1), '<item objectid="1"/>'))
    archive = SafeZip(data, "the 3MF package")
    info = archive.zip.getinfo("3D/3dmodel.model")
    assert b"".join(threemf_package.read_part(archive, info, info.file_size)) == archive.zip.read(info)
    with pytest.raises(MeshError) as caught:
        for _ in threemf_package.read_part(archive, info, 500):
            pass
    assert caught.value.status == 413 and "inflates past 500 bytes" in caught.value.message


def test_truncated_and_non_zip_data_are_refused():
    data = package(model(mesh_object(1), '<item objectid="1"/>'))
    assert "truncated or damaged" in refused(data[: len(data) // 2]).message
    assert "does not start like one" in refused(b"solid cube\nendsolid\n").message
    assert "does not start like one" in refused(b"").message


def test_too_many_entries_is_a_413():
    extra = {f"Metadata/{i}.txt": b"" for i in range(MAX_ENTRIES)}
    error = refused(package(model(mesh_object(1), '<item objectid="1"/>'), extra=extra))
    assert error.status == 413 and "entries" in error.message


# ------------------------------------------------------------------------------------- properties

VALID = package(model(
    '<m:colorgroup id="5"><m:color color="#FF0000"/><m:color color="#00FF00"/></m:colorgroup>'
    + mesh_object(1, 'pid="5" pindex="0"', {1: 'p1="1" p2="0"'})
    + '<object id="2"><components><component objectid="1" transform="1 0 0 0 1 0 0 0 1 1 1 1"/>'
      '</components></object>', '<item objectid="2"/><item objectid="1"/>'))
VALID_XML = zipfile.ZipFile(io.BytesIO(VALID)).read("3D/3dmodel.model").decode()


def _only_mesh_errors(data: bytes) -> None:
    try:
        mesh = read_3mf(data, 1000)
    except MeshError as exc:
        assert 400 <= exc.status < 500 and exc.message
    else:
        assert mesh.vertices.ndim == 2 and mesh.faces.shape[1] == 3


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=2000) | st.binary(max_size=200).map(lambda b: b"PK\x03\x04" + b))
def test_random_bytes_only_raise_mesh_errors(data):
    _only_mesh_errors(data)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(st.integers(0, len(VALID) - 1), st.integers(0, 255)), min_size=1, max_size=8))
def test_mutated_packages_only_raise_mesh_errors(edits):
    data = bytearray(VALID)
    for at, value in edits:
        data[at] = value
    _only_mesh_errors(bytes(data))


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, len(VALID_XML) - 1), st.integers(0, 3),
                          st.sampled_from(list('<>/&";=#-.e 0123456789xyzpv') + ["nan", "99", "-1", "<!--"])),
                min_size=1, max_size=6))
def test_mutated_model_xml_only_raises_mesh_errors(edits):
    text = VALID_XML
    for at, cut, insert in edits:
        text = text[:at] + insert + text[at + cut :]
    _only_mesh_errors(package(text))


def sometimes(good: st.SearchStrategy, bad: list) -> st.SearchStrategy:
    """Mostly ``good``, now and then one of ``bad``."""
    return st.tuples(st.integers(0, 9), good, st.sampled_from(bad)).map(lambda t: t[2] if t[0] == 9 else t[1])


@st.composite
def random_models(draw: st.DrawFn) -> str:
    """Small models whose references, indices, properties and transforms mostly make sense."""
    group_ids = draw(st.lists(st.integers(1, 3), unique=True, max_size=3))
    object_ids = draw(st.lists(st.integers(4, 8), unique=True, min_size=1, max_size=4))
    obj_ref = sometimes(st.sampled_from(object_ids), [0, 1, 9, 2**31])
    group_ref = sometimes(st.sampled_from(group_ids or [1]), [0, 4, 9])
    index = sometimes(st.integers(0, 3), [-1, -2, 7, 2**40])
    number = sometimes(st.sampled_from(["0", "1", "-1", "2.5", "3e2"]), ["1e308", "nan", "x", ""])
    resources = []
    for gid in group_ids:
        kind = draw(st.sampled_from(["basematerials", "m:colorgroup", "m:texture2dgroup"]))
        child = {"basematerials": '<base name="b" displaycolor="#{}"/>',
                 "m:colorgroup": '<m:color color="#{}"/>',
                 "m:texture2dgroup": '<m:tex2coord u="0" v="0" w="{}"/>'}[kind]
        colours = draw(st.lists(sometimes(st.sampled_from(["FF0000", "00ff0080", "123456"]), ["1", "xyz"]),
                                min_size=1, max_size=4))
        resources.append(f'<{kind} id="{gid}">{"".join(child.format(c) for c in colours)}</{kind}>')
    for oid in object_ids:
        attrs = draw(st.sampled_from(["", 'pid="{}" pindex="{}"'])).format(draw(group_ref), draw(index))
        if draw(st.booleans()):
            n = draw(st.integers(4, 6))
            vs = "".join(f'<vertex x="{draw(number)}" y="{k}" z="{k * k}"/>' for k in range(n))
            ts = "".join(f'<triangle v1="{draw(index)}" v2="{draw(index)}" v3="{draw(index)}" '
                         + draw(st.sampled_from(["", 'p1="{1}"', 'pid="{0}" p1="{1}" p3="{2}"'])).format(
                             draw(group_ref), draw(index), draw(index)) + "/>"
                         for _ in range(draw(st.integers(1, 4))))
            body = f"<mesh><vertices>{vs}</vertices><triangles>{ts}</triangles></mesh>"
        else:
            body = "<components>" + "".join(
                f'<component objectid="{draw(obj_ref)}" transform="1 0 0 0 {draw(number)} 0 0 0 1 0 0 0"/>'
                for _ in range(draw(st.integers(0, 3)))) + "</components>"
        resources.append(f'<object id="{oid}" {attrs}>{body}</object>')
    items = "".join(f'<item objectid="{draw(obj_ref)}" transform="-1 0 0 0 1 0 0 0 {draw(number)} 0 0 0"/>'
                    for _ in range(draw(st.integers(1, 3))))
    return model("".join(resources), items)


@settings(max_examples=300, deadline=None)
@given(random_models())
def test_random_models_only_raise_mesh_errors_or_give_consistent_meshes(xml):
    try:
        mesh = read_3mf(package(xml), 1000)
    except MeshError as exc:
        assert 400 <= exc.status < 500 and exc.message
        return
    assert np.isfinite(mesh.vertices).all()
    assert mesh.faces.min() >= 0 and mesh.faces.max() < len(mesh.vertices)
    if mesh.parts:
        assert mesh.face_parts is not None and len(mesh.face_parts) == len(mesh.faces)
        assert 0 <= mesh.face_parts.min() and mesh.face_parts.max() < len(mesh.parts)
    else:
        assert mesh.face_parts is None and mesh.corner_colors is None
    if mesh.corner_colors is not None:
        assert mesh.corner_colors.shape == (len(mesh.faces), 3, 3)
        assert ((mesh.corner_colors >= 0) & (mesh.corner_colors <= 1)).all()


def test_facet_never_hands_a_3mf_to_trimesh(monkeypatch):
    """trimesh's 3MF reader inflates zip entries without a bound and lets lxml expand internal
    entities: every 3MF, by path or by bytes, goes through Facet's own reader only."""
    pytest.importorskip("trimesh")
    from trimesh.exchange import load as trimesh_load

    from app.mesh.load import load_bytes

    def refuse(*args, **kwargs):
        raise AssertionError("trimesh's 3MF reader was called")

    monkeypatch.setitem(trimesh_load.mesh_loaders, "3mf", refuse)
    data = package(model(mesh_object(1), '<item objectid="1"/>'))
    mesh = load_bytes(data, "3mf", "tetra.3mf")
    assert mesh.faces.shape == (4, 3)
    with pytest.raises(MeshError):
        load_bytes(data[: len(data) // 2], "3mf", "cut.3mf")
