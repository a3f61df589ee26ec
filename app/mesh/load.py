"""Loading mesh files: format by extension or sniffed, prechecked (app/mesh/precheck.py), parsed
(binary STL by numpy, everything else by trimesh from bytes, external references refused),
vertices merged, then validated and normalised into a ``Mesh`` (app/mesh/model.py)."""

from __future__ import annotations

import hashlib
import io
import os
import re
from pathlib import Path
from typing import Any, cast

import numpy as np

from app.common.errors import MeshError
from app.mesh.model import Mesh, build_mesh, unit_normals, validate_arrays
from app.mesh.normals import group_rows
from app.mesh.precheck import binary_stl_count, precheck
from app.settings import FORMATS, MAX_TRIANGLES, TEXT_FORMATS


class _NoExternalFiles:
    """A trimesh resolver that refuses every external reference (OBJ mtllib, glTF uri, textures)."""

    def get(self, key: str) -> bytes:
        shown = repr(str(key)[:80])
        raise MeshError(f"the mesh refers to an external file ({shown}); only self-contained files work")

    __getitem__ = get

    def __contains__(self, key: object) -> bool:
        return False

    def keys(self) -> list[str]:
        return []

    def namespaced(self, namespace: str) -> _NoExternalFiles:
        return self

    def write(self, name: str, data: bytes) -> None:
        raise MeshError("writing files is not allowed")


def _file_type(value: str) -> str:
    t = str(value).strip().lower().lstrip(".")
    if t not in FORMATS:
        shown = t[:20] or "(none)"
        raise MeshError(f"unsupported mesh format '{shown}'; supported: {', '.join(FORMATS)}", 415)
    return t


def _sniff(data: bytes) -> str:
    if data[:4] == b"glTF":
        return "glb"
    if binary_stl_count(data) is not None:
        return "stl"
    head = data[:1024].lstrip(b"\xef\xbb\xbf \t\r\n")
    if head[:5].lower() == b"solid":
        return "stl"
    if head[:3] == b"ply":
        return "ply"
    if re.match(rb"[A-Z]*OFF\b", head):
        return "off"
    if head[:1] == b"{" and b'"asset"' in data[:1 << 16]:
        return "gltf"
    if re.search(rb"(?m)^[ \t]*v[ \t]", data[:1 << 16]) and re.search(rb"(?m)^[ \t]*f[ \t]", data):
        return "obj"
    names = ", ".join(FORMATS)
    raise MeshError(f"could not recognise the mesh format; name the file type ({names})", 415)


def stored_vertex_normals(geom: Any) -> np.ndarray | None:
    """The vertex normals a trimesh loader read from the file, or None if the file had none.

    trimesh keeps them in its private cache, ``geom._cache.cache["vertex_normals"]``: the public
    ``geom.vertex_normals`` would compute them where the file has none (in Python, without scipy)
    and re-hash the arrays. This internal is checked (``internals_report``, tests/mesh); without it
    the file's normals are recomputed, never an error."""
    cache = getattr(getattr(geom, "_cache", None), "cache", None)
    normals = cache.get("vertex_normals") if isinstance(cache, dict) else None
    return None if normals is None else np.asarray(normals, dtype=np.float64)


def internals_report() -> list[str]:
    """The trimesh internals this module relies on that the installed trimesh lacks."""
    import trimesh  # only when asked (facet info, the service's start-up)

    probe = trimesh.Trimesh(
        vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]], vertex_normals=[[0, 0, 1]] * 3,
        process=False,
    )
    if stored_vertex_normals(probe) is not None:
        return []
    return ["trimesh Trimesh._cache.cache['vertex_normals']"]


def scene_arrays(
    scene: Any, max_triangles: int = MAX_TRIANGLES
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """All triangle geometry of a trimesh Scene as one mesh, scene-graph transforms applied.
    Normals only if every part had normals from the file (read from trimesh's cache, where the
    loaders put them; the property itself would compute them)."""
    vs, fs, ns = [], [], []
    offset, all_normals = 0, True
    nodes = scene.graph.nodes_geometry
    placed = [getattr(scene.geometry.get(scene.graph[node][1]), "faces", None) for node in nodes]
    total = sum(0 if faces is None else len(faces) for faces in placed)
    if total > max_triangles:
        raise MeshError(f"the mesh has {total} triangles, more than the limit of {max_triangles}", 413)
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        faces = getattr(geom, "faces", None)
        if geom is None or faces is None or len(faces) == 0:
            continue  # point clouds, paths
        v = np.asarray(geom.vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        n = stored_vertex_normals(geom)
        m = np.asarray(transform, dtype=np.float64)
        if not np.array_equal(m, np.eye(4)):
            a = m[:3, :3]
            v = v @ a.T + m[:3, 3]
            det = float(np.linalg.det(a))
            n = n @ np.linalg.inv(a) if (n is not None and det != 0.0) else None
            if det < 0:
                f = f[:, ::-1]
        vs.append(v)
        fs.append(f + offset)
        offset += len(v)
        if n is None or n.shape != v.shape:
            all_normals = False
        else:
            ns.append(n)
    if not vs:
        raise MeshError("the file contains no triangles")
    return np.vstack(vs), np.vstack(fs), (np.vstack(ns) if all_normals else None)


_STL_RECORD = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attributes", "<u2")])


def _binary_stl(data: bytes, count: int) -> tuple[np.ndarray, np.ndarray, None]:
    """A well-formed binary STL straight from its bytes with numpy (what trimesh's loader does
    with process=False, without importing trimesh): one vertex per corner, faces in order."""
    corners = np.frombuffer(data, dtype=_STL_RECORD, count=count, offset=84)["corners"]
    faces = np.arange(3 * count, dtype=np.int64).reshape(-1, 3)
    return corners.reshape(-1, 3).astype(np.float64), faces, None


def _load_trimesh(
    payload: bytes, ftype: str, max_triangles: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    try:
        import trimesh

        resolver = cast(Any, _NoExternalFiles())
        scene = trimesh.load_scene(
            io.BytesIO(payload), file_type=ftype, resolver=resolver, process=False, skip_materials=True
        )
        return scene_arrays(scene, max_triangles)
    except MeshError:
        raise
    except Exception as exc:  # any parser failure (truncated, garbage, hostile) is bad input
        detail = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise MeshError(f"could not read the {ftype.upper()} data: {detail}") from exc


def load_bytes(
    data: bytes, ftype: str, name: str, max_triangles: int = MAX_TRIANGLES, content_hash: str | None = None
) -> Mesh:
    """Parse ``data`` of type ``ftype`` into a Mesh. ``content_hash``: the sha256 of ``data`` when
    the caller already computed it (the upload store, the batch reader), so it is not hashed twice."""
    if not data:
        raise MeshError("the mesh file is empty")
    precheck(data, ftype, max_triangles)
    payload = data
    if ftype in TEXT_FORMATS or (ftype == "stl" and binary_stl_count(data) is None):
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:  # trimesh would need charset_normalizer for this
            payload = data.decode("latin-1").encode("utf-8")
    count = binary_stl_count(data) if ftype == "stl" else None
    if count:  # the common thumbnail input: no trimesh import, no Python per triangle
        v, f, n = _binary_stl(data, count)
    else:
        v, f, n = _load_trimesh(payload, ftype, max_triangles)
    validate_arrays(v, f, max_triangles)
    n = unit_normals(n, len(v))
    # merge duplicate vertices (STL stores none shared); with normals only equal position+normal
    first, inverse = group_rows(v if n is None else np.hstack([v, n]))
    if len(first) < len(v):
        v, f = v[first], inverse[f]
        n = None if n is None else n[first]
    return build_mesh(name, v, f, n, content_hash or hashlib.sha256(data).hexdigest())


def load_mesh(
    source: bytes | str | os.PathLike[str],
    file_type: str | None = None,
    name: str | None = None,
    max_triangles: int = MAX_TRIANGLES,
    *,
    content_hash: str | None = None,
) -> Mesh:
    """Load a mesh from a path (type from the extension unless given) or from bytes (type given
    or sniffed). External references are never followed; any failure raises MeshError.
    ``content_hash``: the sha256 of the bytes, when the caller has it already."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        if not data:
            raise MeshError("the mesh file is empty")
        ftype = _file_type(file_type) if file_type else _sniff(data)
        return load_bytes(data, ftype, name or "mesh", max_triangles, content_hash)
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        ftype = _file_type(file_type if file_type else path.suffix)
        try:
            data = path.read_bytes()  # read it ourselves: trimesh gets bytes, never the directory
        except OSError as exc:
            raise MeshError(f"cannot read the mesh file '{path.name}': {exc.strerror or exc}") from exc
        return load_bytes(data, ftype, name or path.stem, max_triangles, content_hash)
    raise MeshError("a mesh source must be bytes or a file path")
