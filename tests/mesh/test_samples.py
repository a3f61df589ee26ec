"""The sample files (meshes/samples/): the committed bytes are what meshes/make_samples.py writes,
every format the readers take has one, and each loads as the tetrahedron it is."""

from __future__ import annotations

import pytest

from app.common import resources
from app.mesh import load_mesh
from app.mesh.samples import sample_bytes
from app.settings import FORMATS
from meshes import make_samples

PARTS = {"obj": ["red", "teal"], "3mf": ["red", "teal"], "glb": ["amber"], "gltf": ["amber"],
         "ply": ["colors"], "stl": [], "off": []}


def test_committed_samples_are_what_the_script_writes():
    folder = make_samples.HERE
    assert sorted(p.name for p in folder.iterdir()) == sorted(make_samples.SAMPLES)
    for name, build in make_samples.SAMPLES.items():
        assert (folder / name).read_bytes() == build(), name
    assert resources.data_folder("meshes").joinpath("samples").is_dir()


@pytest.mark.parametrize("kind", FORMATS)
def test_every_format_has_a_sample_that_loads(kind):
    data, siblings = sample_bytes(kind)
    assert (siblings is not None) == (kind == "obj")
    mesh = load_mesh(data, kind, siblings=siblings)
    assert (len(mesh.vertices), len(mesh.faces)) == (4, 4)
    names = sorted(p.name for p in mesh.materials.parts) if mesh.materials is not None else []
    assert names == PARTS[kind]
    assert mesh.notes == ()
