"""Meshes: the ``Mesh`` model (normalised, validated, hashed), loading files and arrays, prechecks
of untrusted files, vertex normals, the built-ins, and the sandbox that guards parsers."""

from app.common.errors import MeshError
from app.mesh.builtins import builtin_info, builtin_names, load_builtin
from app.mesh.load import load_mesh
from app.mesh.model import Mesh, MeshMaterials, VertexNormals, mesh_from_arrays
from app.mesh.normals import WEIGHTINGS, face_normals, vertex_normals
from app.mesh.parsed import FileMaterial, ParsedMesh

__all__ = [
    "WEIGHTINGS", "FileMaterial", "Mesh", "MeshError", "MeshMaterials", "ParsedMesh", "VertexNormals",
    "builtin_info", "builtin_names", "face_normals", "load_builtin", "load_mesh", "mesh_from_arrays",
    "vertex_normals",
]
