"""trimesh's results as Facet's: every triangle geometry a trimesh Scene places, transformed, in
graph order (``placed_geometry``), joined into one ``ParsedMesh`` (``join``) or arrays
(``scene_arrays``, also for trimesh objects given to the Python API); the loader's bytes-only
resolvers; the trimesh internals relied on (``internals_report``)."""

from __future__ import annotations

import io
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from app.common.errors import MeshError
from app.mesh.parsed import ParsedMesh
from app.settings import MAX_TRIANGLES


class NoExternalFiles:
    """A trimesh resolver that refuses every external reference (OBJ mtllib, glTF uri, textures)."""

    def get(self, key: str) -> bytes:
        shown = repr(str(key)[:80])
        raise MeshError(f"the mesh refers to an external file ({shown}); only self-contained files work")

    __getitem__ = get

    def __contains__(self, key: object) -> bool:
        return False

    def keys(self) -> list[str]:
        return []

    def namespaced(self, namespace: str) -> NoExternalFiles:
        return self

    def write(self, name: str, data: bytes) -> None:
        raise MeshError("writing files is not allowed")


class GivenFiles(NoExternalFiles):
    """A trimesh resolver over bytes read beforehand, by name; any other name is refused."""

    def __init__(self, files: Mapping[str, bytes]):
        self.files = dict(files)

    def get(self, key: str) -> bytes:
        if key in self.files:
            return self.files[key]
        return super().get(key)

    __getitem__ = get

    def __contains__(self, key: object) -> bool:
        return key in self.files

    def keys(self) -> list[str]:
        return list(self.files)


@contextmanager
def parser_errors(ftype: str) -> Iterator[None]:
    """Any parser failure (truncated, garbage, hostile) as a MeshError naming the format."""
    try:
        yield
    except MeshError:
        raise
    except Exception as exc:
        detail = " ".join(str(exc).split())[:160] or type(exc).__name__
        raise MeshError(f"could not read the {ftype.upper()} data: {detail}") from exc


def load_scene(payload: bytes, ftype: str, resolver: NoExternalFiles, skip_materials: bool = True,
               label: str | None = None) -> Any:
    """trimesh.load_scene over bytes with a bytes-only resolver (nothing is opened by name);
    failures name the format as ``label`` (default ``ftype``)."""
    import trimesh

    with parser_errors(label or ftype):
        return trimesh.load_scene(io.BytesIO(payload), file_type=ftype, resolver=cast(Any, resolver),
                                  process=False, skip_materials=skip_materials)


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
    """The trimesh internals this package relies on that the installed trimesh lacks."""
    import trimesh  # only when asked (facet info, the service's start-up)

    probe = trimesh.Trimesh(
        vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0]], faces=[[0, 1, 2]], vertex_normals=[[0, 0, 1]] * 3,
        process=False,
    )
    if stored_vertex_normals(probe) is not None:
        return []
    return ["trimesh Trimesh._cache.cache['vertex_normals']"]


@dataclass
class Placed:
    """One placement of a triangle geometry: vertices transformed, faces local to them (winding
    reversed under a mirroring transform), normals from the file or None."""

    name: str  # the geometry's name in the scene
    geometry: Any
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None


def placed_geometry(scene: Any, max_triangles: int = MAX_TRIANGLES) -> list[Placed]:
    """Every triangle geometry the scene graph places, in graph order, transforms applied."""
    nodes = scene.graph.nodes_geometry
    placed = [getattr(scene.geometry.get(scene.graph[node][1]), "faces", None) for node in nodes]
    total = sum(0 if faces is None else len(faces) for faces in placed)
    if total > max_triangles:
        raise MeshError(f"the mesh has {total} triangles, more than the limit of {max_triangles}", 413)
    out = []
    for node in nodes:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        faces = getattr(geom, "faces", None)
        if geom is None or faces is None or len(faces) == 0:
            continue  # point clouds, paths
        v = np.asarray(geom.vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise MeshError(f"a geometry of the file has vertices of shape {v.shape} and faces of shape "
                            f"{f.shape}; a triangle mesh has (N, 3) and (F, 3)")
        n = stored_vertex_normals(geom)
        m = np.asarray(transform, dtype=np.float64)
        if not np.array_equal(m, np.eye(4)):
            a = m[:3, :3]
            v = v @ a.T + m[:3, 3]
            det = float(np.linalg.det(a))
            n = n @ np.linalg.inv(a) if (n is not None and det != 0.0) else None
            if det < 0:
                f = f[:, ::-1]
        out.append(Placed(str(geom_name), geom, v, f, n if n is not None and n.shape == v.shape else None))
    if not out:
        raise MeshError("the file contains no triangles")
    return out


def join(placed: list[Placed]) -> ParsedMesh:
    """The placements as one mesh, in order. Normals only if every placement had normals from the
    file (read from trimesh's cache, where the loaders put them)."""
    offsets = np.cumsum([0] + [len(p.vertices) for p in placed])
    vertices = np.vstack([p.vertices for p in placed])
    faces = np.vstack([p.faces + offset for p, offset in zip(placed, offsets, strict=False)])
    normals = [p.normals for p in placed]
    joined = None if any(n is None for n in normals) else np.vstack(cast(list[np.ndarray], normals))
    return ParsedMesh(vertices, faces, joined)


def scene_arrays(
    scene: Any, max_triangles: int = MAX_TRIANGLES
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """All triangle geometry of a trimesh Scene as one mesh, scene-graph transforms applied."""
    mesh = join(placed_geometry(scene, max_triangles))
    return mesh.vertices, mesh.faces, mesh.normals
