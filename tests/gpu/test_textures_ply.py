"""A PLY with a ``comment TextureFile`` draws like the same quad as a GLB (issue 20 item 3): the
four different corners land where glTF puts them (upright), the oracle agrees."""

from __future__ import annotations

import numpy as np

from app.mesh import load_mesh
from app.scene import Output, Scene
from tests.gpu.test_textures import HEAD_ON, check
from tests.mesh.test_textures_ply import PNG, ply_face_texcoords
from tests.textured_files import quad_glb

NEAREST = {"magFilter": 9728, "minFilter": 9728, "wrapS": 33071, "wrapT": 33071}


def test_a_textured_ply_is_upright_like_the_glb(renderer) -> None:
    scene = Scene(output=Output(width=64, height=64, samples=1), lights=[], ambient=(1.0, 1.0, 1.0),
                  material={"ka": 1.0}, camera=HEAD_ON)
    ply = load_mesh(ply_face_texcoords(), "ply", siblings={"my tex.png": PNG})
    ply_frame = check(renderer, "tex-ply-quad", scene, ply, "flat")
    glb_frame = renderer.render(scene, load_mesh(quad_glb(PNG, sampler=NEAREST), "glb"), shading="flat")
    covered = (ply_frame.alpha > 0.5) & (glb_frame.alpha > 0.5)
    assert covered.mean() > 0.3
    # the PLY's sampler is REPEAT + linear (an MTL's default), the GLB's CLAMP + nearest, so the
    # values differ near texel edges; the corner texels' hue is the proof of orientation
    for row, col, channel in ((12, 12, 0), (12, 51, 1), (51, 12, 2)):  # red top-left, green, blue
        assert int(np.argmax(glb_frame.rgb[row, col])) == channel and glb_frame.rgb[row, col].max() > 0.98
        assert int(np.argmax(ply_frame.rgb[row, col])) == channel and ply_frame.rgb[row, col].max() > 0.6
