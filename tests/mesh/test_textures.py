"""Reading base-colour textures (issue 20): only PNG/JPEG/WebP opened, oversized headers refused
before decoding, an unusable texture a note naming it (never an error); glTF texCoord, transform,
sampler and factor defaults; OBJ map_Kd names and options and the vt origin; files beside a
path; decoding no larger than the output can show, cached; the hash covers the texels."""

from __future__ import annotations

import json
import math
import struct
import time
import zlib

import numpy as np
import pytest

from app.mesh import FileMaterial, load_mesh, mesh_from_arrays
from app.mesh.mtl import parse_map
from app.mesh.texture import (
    LINEAR,
    MAX_TEXTURE_PIXELS,
    NEAREST,
    Sampler,
    Texture,
    decoded_texels,
    open_texture,
    reduction,
)
from app.plan import build_plan
from app.plan.surfaces import texture_side
from app.scene import Output, Scene
from tests.textured_files import (
    CORNERS,
    QUAD_UV,
    data_uri,
    image_bytes,
    quad_glb,
    quad_gltf_with_uri,
    quad_obj,
)


def png_header(width: int, height: int) -> bytes:
    """A PNG claiming width × height (IHDR), with one tiny IDAT: a bomb's header."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    pixels = chunk(b"IDAT", zlib.compress(b"\0" * 64))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + pixels + chunk(b"IEND", b"")


def test_only_png_jpeg_and_webp_are_opened() -> None:
    for fmt in ("PNG", "JPEG", "WEBP"):
        assert isinstance(open_texture(image_bytes(CORNERS, fmt), f"t.{fmt}"), Texture)
    for fmt in ("TIFF", "GIF", "BMP"):  # whatever the name says
        note = open_texture(image_bytes(CORNERS, fmt), "disguised.png")
        assert isinstance(note, str) and "'disguised.png' is not used" in note and "factor colour" in note
    eps = b"%!PS-Adobe-3.0 EPSF-3.0\n%%BoundingBox: 0 0 10 10\nshowpage\n"
    assert isinstance(open_texture(eps, "eps.png"), str)


def test_a_huge_header_is_refused_before_decoding() -> None:
    start = time.process_time()
    note = open_texture(png_header(40000, 40000), "bomb.png")
    assert isinstance(note, str) and "bomb.png" in note and str(MAX_TEXTURE_PIXELS) in note
    assert time.process_time() - start < 0.5  # a header read; decoding 1.6e9 pixels would take minutes


def test_a_damaged_texture_is_a_note() -> None:
    whole = image_bytes(np.random.default_rng(1).integers(0, 255, (64, 64, 3)))
    for damaged in (whole[: len(whole) // 2], b"", b"\x89PNG\r\n\x1a\n" + b"\0" * 40):
        note = open_texture(damaged, "broken.png")
        assert isinstance(note, str) and "'broken.png' is not used" in note


def test_gltf_reads_factor_default_texcoord_transform_and_sampler() -> None:
    png = image_bytes(CORNERS)
    sampler = {"magFilter": NEAREST, "minFilter": 9984, "wrapS": 33648, "wrapT": 33071}
    rotation = math.pi / 2
    info = {"index": 0, "texCoord": 0, "extensions": {"KHR_texture_transform": {
        "offset": [0.25, 0.0], "rotation": rotation, "scale": [2.0, 1.0], "texCoord": 1}}}
    second = QUAD_UV * 0.5
    mesh = load_mesh(quad_glb(png, sampler=sampler, texture_info=info, extra_uv=[second]), "glb")
    materials = mesh.materials
    assert materials is not None and materials.textured and mesh.notes == ()
    part = materials.parts[0]
    assert part.diffuse_color == (1.0, 1.0, 1.0) and part.texture == "glTF image 0"  # factor 1, not 0.4
    texture = materials.textures[0]
    assert texture.sampler == Sampler("mirror", "clamp", NEAREST, 9984)
    assert (texture.width, texture.height) == (4, 4)
    c, s = math.cos(rotation), math.sin(rotation)
    matrix = np.array([[1, 0, 0.25], [0, 1, 0], [0, 0, 1]]) @ np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    matrix = matrix @ np.diag([2.0, 1.0, 1.0])
    expected = second @ matrix[:2, :2].T + matrix[:2, 2]  # set 1 (the extension's texCoord), transformed
    faces = mesh.faces
    np.testing.assert_allclose(materials.corner_uvs, expected[np.array([[0, 1, 2], [0, 2, 3]])], atol=1e-6)
    assert faces.shape == (2, 3)


def test_gltf_images_from_data_uris_files_and_bad_names() -> None:
    png = image_bytes(CORNERS)
    data = json.dumps(quad_gltf_with_uri(data_uri(png)))
    assert load_mesh(data.encode(), "gltf").materials.textured
    given = json.dumps(quad_gltf_with_uri("tex.png")).encode()
    assert load_mesh(given, "gltf", siblings={"tex.png": png}).materials.textured
    alone = load_mesh(given, "gltf")  # self-contained upload: the image is not there
    assert alone.materials is None or not alone.materials.textured
    assert any("'tex.png' is not used" in n and "alone" in n for n in alone.notes)
    for bad, why in (("../tex.png", "climbs out"), ("/etc/passwd", "absolute"), ("http://x/t.png", "URL")):
        mesh = load_mesh(json.dumps(quad_gltf_with_uri(bad)).encode(), "gltf", siblings={"tex.png": png})
        assert any(why in note for note in mesh.notes), bad


def test_a_primitive_without_its_texcoord_keeps_the_factor_colour() -> None:
    mesh = load_mesh(quad_glb(image_bytes(CORNERS), texture_info={"index": 0, "texCoord": 3}), "glb")
    assert mesh.materials is not None and not mesh.materials.textured
    assert any("TEXCOORD_3" in note for note in mesh.notes)


def test_mtl_map_options_are_not_part_of_the_name() -> None:
    assert parse_map(" fuze uv.jpg").name == "fuze uv.jpg"
    parsed = parse_map("-s 2 3 1 -o 0.5 0.25 -clamp on -bm 0.2 -mm 0 1 -imfchan l my  file.png")
    assert parsed.name == "my  file.png" and parsed.scale == (2.0, 3.0) and parsed.offset == (0.5, 0.25)
    assert parsed.clamp
    assert parse_map("-s 3 t.png").scale == (3.0, 1.0) and parse_map("-blendu off") is None


def test_obj_vt_origin_is_flipped_and_options_apply() -> None:
    png = image_bytes(CORNERS)
    obj, mtl = quad_obj("map_Kd -o 0.5 0 -clamp on tex ture.png")
    mesh = load_mesh(obj, "obj", siblings={"quad.mtl": mtl, "tex ture.png": png})
    materials = mesh.materials
    assert materials is not None and materials.textured and mesh.notes == ()
    assert materials.textures[0].sampler.wrap_s == "clamp"
    top_left = np.flatnonzero(np.all(np.isclose(mesh.vertices, mesh.to_normalized([-1, 1, 0])), axis=1))
    corner = np.argwhere(mesh.faces == top_left[0])[0]
    np.testing.assert_allclose(materials.corner_uvs[corner[0], corner[1]], (0.5, 0.0))  # vt (0, 1) + -o


def test_obj_texture_problems_are_notes(tmp_path) -> None:
    obj, mtl = quad_obj("map_Kd missing.png")
    mesh = load_mesh(obj, "obj", siblings={"quad.mtl": mtl})
    assert not mesh.materials.textured and any("'missing.png' is not used" in n for n in mesh.notes)
    (tmp_path / "quad.obj").write_bytes(obj)
    (tmp_path / "quad.mtl").write_bytes(quad_obj("map_Kd outside.png")[1])
    (tmp_path.parent / "secret.png").write_bytes(image_bytes(CORNERS))
    (tmp_path / "outside.png").symlink_to(tmp_path.parent / "secret.png")
    mesh = load_mesh(tmp_path / "quad.obj")
    assert not mesh.materials.textured and any("leaves the mesh's folder" in n for n in mesh.notes)


def test_a_path_reads_the_textures_beside_it(tmp_path) -> None:
    obj, mtl = quad_obj("map_Kd my tex.png")
    (tmp_path / "quad.obj").write_bytes(obj)
    (tmp_path / "quad.mtl").write_bytes(mtl)
    (tmp_path / "my tex.png").write_bytes(image_bytes(CORNERS))
    mesh = load_mesh(tmp_path / "quad.obj")
    assert mesh.materials.textured and mesh.describe()["parts"][0]["texture"] == "my tex.png (4×4)"
    (tmp_path / "quad.gltf").write_text(json.dumps(quad_gltf_with_uri("my%20tex.png")))
    assert load_mesh(tmp_path / "quad.gltf").materials.textured
    (tmp_path / "my tex.png").write_bytes(image_bytes(CORNERS[::-1]))
    assert load_mesh(tmp_path / "quad.obj").content_hash != mesh.content_hash  # the texels are hashed


def test_decoding_is_no_larger_than_the_output_can_show() -> None:
    rng = np.random.default_rng(3)
    big = open_texture(image_bytes(rng.integers(0, 255, (512, 256, 3)), "JPEG"), "big.jpg")
    assert isinstance(big, Texture)
    assert [reduction(big, side) for side in (512, 300, 256, 128, 64, 1)] == [1, 1, 2, 4, 8, 512]
    small = decoded_texels(big, 64)
    assert small.shape == (64, 32, 4) and small.dtype == np.uint8 and not small.flags.writeable
    assert decoded_texels(big, 64) is small  # cached by content hash and size
    assert decoded_texels(big, 600).shape == (512, 256, 4)
    uvs = np.array([[0.0, 0.0], [0.25, 0.5]])  # the part uses half the texture: twice the texels
    assert texture_side(Output(width=128, height=96), uvs) == 256
    mesh = load_mesh(quad_glb(image_bytes(rng.integers(0, 255, (256, 256, 3)))), "glb")
    plan = build_plan(Scene(output=Output(width=64, height=64)), mesh)
    assert plan.lighting.surfaces.textures[0].texels.shape == (64, 64, 4)


def test_a_long_texture_is_reduced_to_what_gl_holds() -> None:
    strip = open_texture(image_bytes(np.zeros((1, 20000, 3), np.uint8)), "strip.png")
    assert isinstance(strip, Texture) and reduction(strip, 100000) == 4  # 20000 / 4 = 5000 <= 8192
    assert decoded_texels(strip, 100000).shape == (1, 5000, 4)


def test_box_reduction_averages_in_linear_light() -> None:
    stripes = np.zeros((2, 2, 3), np.uint8)
    stripes[:, 1] = 255  # black and white columns: their mean is linear 0.5, sRGB 188
    texture = open_texture(image_bytes(stripes), "stripes.png", Sampler(mag_filter=LINEAR))
    assert isinstance(texture, Texture)
    assert abs(int(decoded_texels(texture, 1)[0, 0, 0]) - 188) <= 1


def test_array_meshes_with_textures_hash_the_texels() -> None:
    vertices = [[-1, -1, 0], [1, -1, 0], [1, 1, 0]]
    uvs = np.zeros((1, 3, 2))
    one, two = (open_texture(image_bytes(rgb), "t.png") for rgb in (CORNERS, CORNERS[::-1]))
    make = lambda t: mesh_from_arrays(vertices, [[0, 1, 2]], parts=(FileMaterial("p"),),  # noqa: E731
                                      corner_uvs=uvs, textures=(t,))
    assert make(one).content_hash != make(two).content_hash
    assert make(one).content_hash == make(one).content_hash
    with pytest.raises(Exception, match="textures do not match its parts"):
        mesh_from_arrays(vertices, [[0, 1, 2]], parts=(FileMaterial("p"),), corner_uvs=uvs,
                         textures=(one, two))


def test_gltf_alpha_modes() -> None:
    png = image_bytes(CORNERS)
    masked = load_mesh(quad_glb(png, material={"alphaMode": "MASK", "alphaCutoff": 0.25}), "glb")
    part = masked.materials.parts[0]
    assert (part.alpha_cutoff, part.opacity) == (0.25, 1.0) and masked.notes == ()
    default = load_mesh(quad_glb(png, material={"alphaMode": "MASK"}), "glb").materials.parts[0]
    assert default.alpha_cutoff == 0.5  # the spec's default cutoff
    opaque = load_mesh(quad_glb(png), "glb").materials.parts[0]
    assert opaque.alpha_cutoff is None and opaque.opacity is None
    blend = load_mesh(quad_glb(png, material={"alphaMode": "BLEND"}), "glb")
    assert blend.materials.parts[0].alpha_cutoff is None and any("BLEND" in n for n in blend.notes)
