"""Meshes: load, validate and normalise (through trimesh), built-ins, content hash.

Every mesh is recentred on its bounding-sphere centre and scaled to radius 1 in float64 here, on
the host, so that a float32 upload keeps its precision whatever the file's units (1e-6 or 1e7).
The bounding sphere is the one centred on the axis-aligned bounding box (not the minimal one), so
normalised vertices satisfy max |v| == 1 and the box is centred on the origin.
Vertex normals live in app.normals and are re-exported here.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.resources
import io
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np

from app.mesh.normals import WEIGHTINGS, face_normals, group_rows, vertex_normals
from app.mesh.precheck import MeshError, binary_stl_count, precheck

__all__ = ["SUPPORTED_FORMATS", "WEIGHTINGS", "Mesh", "MeshError", "builtin_info", "builtin_names",
           "face_normals", "load_builtin", "load_mesh", "mesh_from_arrays", "vertex_normals"]

SUPPORTED_FORMATS = ("stl", "obj", "ply", "off", "glb", "gltf")
_TEXT_FORMATS = ("obj", "off", "gltf")
_DATA_PACKAGES = ("app.mesh_data",)  # pyproject maps this package to meshes/ (built-in PLY files)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A validated triangle mesh in normalised space (bounding sphere: centre 0, radius 1).

    The arrays are read-only (meshes are cached and shared)."""

    name: str
    vertices: np.ndarray  # (V, 3) float64, normalised
    faces: np.ndarray  # (F, 3) int64, valid indices into vertices
    normals: np.ndarray | None  # (V, 3) float64 unit vertex normals from the file, or None
    center: np.ndarray  # (3,) float64 bounding-sphere centre in the file's units
    radius: float  # bounding-sphere radius in the file's units (> 0)
    content_hash: str  # sha256 hex of the source bytes
    closed: bool  # watertight and consistently wound

    def __post_init__(self) -> None:
        for arr in (self.vertices, self.faces, self.normals, self.center):
            if arr is not None:
                arr.flags.writeable = False

    @property
    def triangle_count(self) -> int:
        return int(len(self.faces))

    def to_normalized(self, points: Any) -> np.ndarray:
        """Points in the file's units -> normalised space: (p - center) / radius, float64."""
        return (np.asarray(points, dtype=np.float64) - self.center) / self.radius


# ---------------------------------------------------------------- validation and normalisation


def _validate(v: np.ndarray, f: np.ndarray, max_triangles: int) -> None:
    if len(v) == 0 or v.ndim != 2 or v.shape[1] != 3:
        raise MeshError("the mesh has no vertices" if v.size == 0 else "vertices must be an (N, 3) array")
    if f.size == 0:
        raise MeshError("the mesh has no triangles")
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError("faces must be an (F, 3) array of vertex indices")
    if len(f) > max_triangles:
        raise MeshError(f"the mesh has {len(f)} triangles, more than the limit of {max_triangles}", 413)
    if not np.isfinite(v).all():
        raise MeshError("the mesh has non-finite (NaN or infinite) vertex coordinates")
    lo, hi = int(f.min()), int(f.max())
    if lo < 0 or hi >= len(v):
        bad = lo if lo < 0 else hi
        raise MeshError(f"a face refers to vertex index {bad}, but the mesh has {len(v)} vertices")


def _unit_normals(n: np.ndarray | None, count: int) -> np.ndarray | None:
    """Unit copies of per-vertex normals, or None if they are absent or unusable."""
    if n is None:
        return None
    n = np.asarray(n, dtype=np.float64)
    if n.shape != (count, 3) or not np.isfinite(n).all():
        return None
    length = np.sqrt(np.einsum("ij,ij->i", n, n))
    if not (length > 1e-12).all():
        return None
    return n / length[:, None]


def _is_closed(f: np.ndarray, nv: int) -> bool:
    """Every edge shared by exactly two faces that traverse it in opposite directions."""
    if ((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 2] == f[:, 0])).any():
        return False
    a, b = f.ravel(), f[:, [1, 2, 0]].ravel()
    keys = np.sort(a * nv + b)
    if (keys[1:] == keys[:-1]).any():
        return False
    return bool(np.array_equal(keys, np.sort(b * nv + a)))


def _build(name: str, v: np.ndarray, f: np.ndarray, normals: np.ndarray | None, digest: str) -> Mesh:
    lo, hi = v.min(axis=0), v.max(axis=0)
    center = 0.5 * lo + 0.5 * hi
    d = v - center
    scale = float(np.abs(d).max())
    if not np.isfinite(scale):
        raise MeshError("the mesh's coordinates are too large")
    if scale == 0.0:
        raise MeshError("all vertices of the mesh are at one point (it has zero size)")
    ds = d / scale
    radius = scale * float(np.sqrt(np.einsum("ij,ij->i", ds, ds).max()))
    return Mesh(
        name=name,
        vertices=d / radius,
        faces=f,
        normals=normals,
        center=center,
        radius=radius,
        content_hash=digest,
        closed=_is_closed(f, len(v)),
    )


def mesh_from_arrays(
    vertices: Any, faces: Any, name: str = "arrays", normals: Any = None, *, max_triangles: int = 5_000_000
) -> Mesh:
    """A Mesh from arrays (validated and normalised like a file; vertices are not merged).
    content_hash is the sha256 of the float64 vertex, int64 face (and normal) bytes."""
    try:
        v = np.ascontiguousarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
        integral = f.dtype.kind in "iu" or bool(np.all(np.isfinite(f) & (f == np.round(f))))
    except (TypeError, ValueError, OverflowError) as exc:
        raise MeshError("vertices and faces must be numeric arrays") from exc
    if not integral:
        raise MeshError("face indices must be integers")
    f = np.array(f, dtype=np.int64)  # a copy: the Mesh freezes its arrays
    _validate(v, f, max_triangles)
    n = None
    if normals is not None:
        n = _unit_normals(np.asarray(normals, dtype=np.float64), len(v))
        if n is None:
            raise MeshError("normals must be finite, non-zero and one per vertex")
    h = hashlib.sha256(b"facet-arrays-v1")
    for arr in (v, f) if n is None else (v, f, n):
        h.update(repr(arr.shape).encode())
        h.update(arr.tobytes())
    return _build(name, v, f, n, h.hexdigest())


# ------------------------------------------------------------------------------ loading files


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
    if t not in SUPPORTED_FORMATS:
        shown = t[:20] or "(none)"
        raise MeshError(f"unsupported mesh format '{shown}'; supported: {', '.join(SUPPORTED_FORMATS)}", 415)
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
    names = ", ".join(SUPPORTED_FORMATS)
    raise MeshError(f"could not recognise the mesh format; name the file type ({names})", 415)


def _collect(scene: Any, max_triangles: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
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
        # the raw cache dict: Cache.__getitem__ would re-hash the arrays (slow, and pointless here)
        n = getattr(getattr(geom, "_cache", None), "cache", {}).get("vertex_normals")
        n = None if n is None else np.asarray(n, dtype=np.float64)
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
        return _collect(scene, max_triangles)
    except MeshError:
        raise
    except Exception as exc:  # any parser failure (truncated, garbage, hostile) is bad input
        detail = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise MeshError(f"could not read the {ftype.upper()} data: {detail}") from exc


def _load_bytes(data: bytes, ftype: str, name: str, max_triangles: int) -> Mesh:
    if not data:
        raise MeshError("the mesh file is empty")
    precheck(data, ftype, max_triangles)
    payload = data
    if ftype in _TEXT_FORMATS or (ftype == "stl" and binary_stl_count(data) is None):
        try:
            data.decode("utf-8")
        except UnicodeDecodeError:  # trimesh would need charset_normalizer for this
            payload = data.decode("latin-1").encode("utf-8")
    count = binary_stl_count(data) if ftype == "stl" else None
    if count:  # the common thumbnail input: no trimesh import, no Python per triangle
        v, f, n = _binary_stl(data, count)
    else:
        v, f, n = _load_trimesh(payload, ftype, max_triangles)
    _validate(v, f, max_triangles)
    n = _unit_normals(n, len(v))
    # merge duplicate vertices (STL stores none shared); with normals only equal position+normal
    first, inverse = group_rows(v if n is None else np.hstack([v, n]))
    if len(first) < len(v):
        v, f = v[first], inverse[f]
        n = None if n is None else n[first]
    return _build(name, v, f, n, hashlib.sha256(data).hexdigest())


def load_mesh(
    source: bytes | str | os.PathLike[str],
    file_type: str | None = None,
    name: str | None = None,
    max_triangles: int = 5_000_000,
) -> Mesh:
    """Load a mesh from a path (type from the extension unless given) or from bytes (type given
    or sniffed). External references are never followed; any failure raises MeshError."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        data = bytes(source)
        if not data:
            raise MeshError("the mesh file is empty")
        ftype = _file_type(file_type) if file_type else _sniff(data)
        return _load_bytes(data, ftype, name or "mesh", max_triangles)
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        ftype = _file_type(file_type if file_type else path.suffix)
        try:
            data = path.read_bytes()  # read it ourselves: trimesh gets bytes, never the directory
        except OSError as exc:
            raise MeshError(f"cannot read the mesh file '{path.name}': {exc.strerror or exc}") from exc
        return _load_bytes(data, ftype, name or path.stem, max_triangles)
    raise MeshError("a mesh source must be bytes or a file path")


# ----------------------------------------------------------------------------------- built-ins


@functools.lru_cache(maxsize=1)
def _data_root() -> Any:
    for package in _DATA_PACKAGES:
        try:
            root = importlib.resources.files(package)
            if root.joinpath("builtins.json").is_file():
                return root
        except (ImportError, TypeError, ValueError):
            continue
    source_tree = Path(__file__).resolve().parents[2] / "meshes"
    if (source_tree / "builtins.json").is_file():
        return source_tree
    raise MeshError("the built-in meshes are not installed", 500)


@functools.lru_cache(maxsize=1)
def _index() -> dict[str, dict[str, Any]]:
    meta = json.loads(_data_root().joinpath("builtins.json").read_text(encoding="utf-8"))
    return {m["name"]: m for m in meta["meshes"]}


def builtin_names() -> list[str]:
    return list(_index())


def builtin_info() -> list[dict[str, Any]]:
    """name, description, triangles, vertices of every built-in mesh."""
    keys = ("name", "description", "triangles", "vertices")
    return [{k: m[k] for k in keys} for m in _index().values()]


def load_builtin(name: str) -> Mesh:
    """A built-in mesh by name (an allow-list, never a path); cached."""
    if not isinstance(name, str) or name not in _index():
        shown = repr(name)[:60]
        raise MeshError(f"unknown built-in mesh {shown}; valid names: {', '.join(builtin_names())}", 404)
    return _load_builtin(name)


@functools.cache
def _load_builtin(name: str) -> Mesh:
    data = _data_root().joinpath(_index()[name]["file"]).read_bytes()
    return _load_bytes(data, "ply", name, max_triangles=1 << 62)
