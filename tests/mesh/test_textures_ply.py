"""PLY ``comment TextureFile`` (issue 20 item 3): the header's image is every face's base-colour
texture, with coordinates per corner (MeshLab's face ``texcoord`` list) or per vertex (``s t``,
``u v``, ``texture_u texture_v``), origin bottom-left like OBJ's; what cannot be used is a note."""

from __future__ import annotations

import numpy as np
import pytest

from app.mesh import load_mesh
from tests.textured_files import CORNERS, QUAD, QUAD_UV, image_bytes

PNG = image_bytes(CORNERS)
OBJ_UV = np.column_stack([QUAD_UV[:, 0], 1.0 - QUAD_UV[:, 1]])  # the quad's uv with the origin bottom-left


def ply_face_texcoords(name: str = "my tex.png") -> bytes:
    """The quad, two triangles, MeshLab's way: a texcoord list of 6 floats per face."""
    lines = ["ply", "format ascii 1.0", f"comment TextureFile {name}", "element vertex 4",
             "property float x", "property float y", "property float z", "element face 2",
             "property list uchar int vertex_indices", "property list uchar float texcoord", "end_header"]
    lines += [" ".join(f"{c:g}" for c in p) for p in QUAD]
    for face in ((0, 1, 2), (0, 2, 3)):
        uv = " ".join(f"{c:g}" for i in face for c in OBJ_UV[i])
        lines.append(f"3 {' '.join(map(str, face))} 6 {uv}")
    return ("\n".join(lines) + "\n").encode()


def ply_vertex_uv(names: tuple[str, str], texture_line: str = "comment TextureFile tex.png") -> bytes:
    """The quad with per-vertex coordinates named ``names`` (Blender writes s t)."""
    lines = ["ply", "format ascii 1.0", texture_line, "element vertex 4", "property float x",
             "property float y", "property float z", f"property float {names[0]}",
             f"property float {names[1]}", "element face 2", "property list uchar int vertex_indices",
             "end_header"]
    lines += [" ".join(f"{c:g}" for c in (*p, *uv)) for p, uv in zip(QUAD, OBJ_UV, strict=True)]
    lines += ["3 0 1 2", "3 0 2 3"]
    return ("\n".join(lines) + "\n").encode()


def expected_uvs() -> np.ndarray:
    return QUAD_UV[np.array([[0, 1, 2], [0, 2, 3]])]  # glTF convention: top-left origin


def test_face_texcoords_with_a_spaced_name_are_the_texture() -> None:
    mesh = load_mesh(ply_face_texcoords(), "ply", siblings={"my tex.png": PNG})
    materials = mesh.materials
    assert materials is not None and materials.textured
    assert [part.texture for part in materials.parts] == ["my tex.png"]
    np.testing.assert_allclose(materials.corner_uvs, expected_uvs(), atol=1e-6)
    assert mesh.notes == ()


@pytest.mark.parametrize("names", [("s", "t"), ("u", "v"), ("texture_u", "texture_v")])
def test_vertex_coordinates_by_every_common_name(names: tuple[str, str]) -> None:
    mesh = load_mesh(ply_vertex_uv(names), "ply", siblings={"tex.png": PNG})
    assert mesh.materials is not None and mesh.materials.textured
    np.testing.assert_allclose(mesh.materials.corner_uvs, expected_uvs(), atol=1e-6)


def test_a_missing_texture_or_missing_coordinates_is_a_note() -> None:
    alone = load_mesh(ply_face_texcoords(), "ply", siblings={})
    assert alone.materials is None
    assert any("my tex.png" in note and "not given beside the mesh" in note for note in alone.notes)
    bare = ply_vertex_uv(("nx", "ny")).replace(b"property float nx", b"property float a").replace(
        b"property float ny", b"property float b")
    uncoordinated = load_mesh(bare, "ply", siblings={"tex.png": PNG})
    assert uncoordinated.materials is None
    assert any("no texture coordinates" in note for note in uncoordinated.notes)


def test_a_path_reads_the_texture_beside_it(tmp_path) -> None:
    (tmp_path / "quad.ply").write_bytes(ply_face_texcoords())
    (tmp_path / "my tex.png").write_bytes(PNG)
    mesh = load_mesh(tmp_path / "quad.ply")
    assert mesh.materials is not None and mesh.materials.textured
    assert mesh.content_hash != load_mesh(ply_face_texcoords(), "ply").content_hash  # the texels count


@pytest.mark.parametrize("name", ["../my tex.png", "/etc/passwd", "sub\\my tex.png"])
def test_a_texture_name_out_of_the_folder_is_never_opened(tmp_path, name: str) -> None:
    inner = tmp_path / "inner"
    inner.mkdir()
    (inner / "quad.ply").write_bytes(ply_face_texcoords(name))
    (tmp_path / "my tex.png").write_bytes(PNG)  # where "../my tex.png" would lead
    mesh = load_mesh(inner / "quad.ply")
    assert mesh.materials is None
    assert any(note.startswith("the texture ") and "is not used" in note for note in mesh.notes)
