"""Meshes: the ``Mesh`` model (normalised, validated, hashed), loading files and arrays with their
own materials (docs/formats.md), the files a mesh names beside itself (siblings), prechecks of
untrusted files, vertex normals, the built-ins, and the sandbox that guards parsers."""

from app.common.errors import MeshError
from app.mesh.builtins import builtin_info, builtin_names, load_builtin
from app.mesh.content_hash import content_digest
from app.mesh.load import load_mesh
from app.mesh.model import Mesh, MeshMaterials, VertexNormals, mesh_from_arrays
from app.mesh.normals import WEIGHTINGS, face_normals, vertex_normals
from app.mesh.parsed import FileMaterial, ParsedMesh
from app.mesh.siblings import gather

__all__ = [
    "WEIGHTINGS", "FileMaterial", "Mesh", "MeshError", "MeshMaterials", "ParsedMesh", "VertexNormals",
    "builtin_info", "builtin_names", "content_digest", "face_normals", "gather", "load_builtin", "load_mesh",
    "mesh_from_arrays", "vertex_normals",
]
