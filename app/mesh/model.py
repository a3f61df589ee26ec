"""The ``Mesh`` model: a validated triangle mesh in normalised space, and how arrays become one.

Every mesh is recentred on its bounding-sphere centre and scaled to radius 1 in float64 here, on
the host, so that a float32 upload keeps its precision whatever the file's units (1e-6 or 1e7).
The bounding sphere is the one centred on the axis-aligned bounding box (not the minimal one), so
normalised vertices satisfy max |v| == 1 and the box is centred on the origin.
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from app.common.errors import MeshError
from app.common.lru import ByteLRU
from app.mesh.content_hash import arrays_digest
from app.mesh.materials import MeshMaterials, validate_materials
from app.mesh.normals import face_normals, vertex_normals
from app.mesh.parsed import FileMaterial
from app.mesh.texture import Texture
from app.scene import Normals
from app.settings import MAX_TRIANGLES, MiB

NORMALS_CACHE_BYTES = 256 * MiB


@dataclass(frozen=True)
class VertexNormals:
    """Indexed vertices with unit vertex normals (app.mesh.normals.vertex_normals): with a crease
    angle, vertices on hard edges are split, so ``positions`` may hold more rows than the mesh."""

    positions: np.ndarray  # (V', 3) float64, normalised space
    normals: np.ndarray  # (V', 3) float64 unit
    faces: np.ndarray  # (F, 3) int64 into positions

    @property
    def nbytes(self) -> int:
        return int(self.positions.nbytes + self.normals.nbytes + self.faces.nbytes)


# one bounded cache for the whole process: the plan (auto), the vertex data and the oracle share it
_vertex_normals: ByteLRU[VertexNormals] = ByteLRU(NORMALS_CACHE_BYTES)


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
    materials: MeshMaterials | None = None  # the file's own materials, None: it has none
    notes: tuple[str, ...] = ()  # what the loader could not honour (e.g. "textures are not sampled")

    def __post_init__(self) -> None:
        arrays = [self.vertices, self.faces, self.normals, self.center]
        if self.materials is not None:
            arrays += self.materials.arrays()
        for arr in arrays:
            if arr is not None:
                arr.flags.writeable = False

    @property
    def triangle_count(self) -> int:
        return int(len(self.faces))

    def to_normalized(self, points: Any) -> np.ndarray:
        """Points in the file's units -> normalised space: (p - center) / radius, float64."""
        return (np.asarray(points, dtype=np.float64) - self.center) / self.radius

    @functools.cached_property
    def face_normals(self) -> tuple[np.ndarray, np.ndarray]:
        """(unit face normals (F, 3), areas (F,)) in normalised space, computed once (read-only)."""
        normals, areas = face_normals(self.vertices, self.faces)
        normals.flags.writeable = False
        areas.flags.writeable = False
        return normals, areas

    def vertex_normals(self, options: Normals) -> VertexNormals:
        """Vertex normals by ``options`` (weighting, crease angle, recompute), computed once per
        (mesh content, options) in a bounded process-wide cache."""
        key = (self.content_hash, options)

        def make() -> VertexNormals:
            positions, normals, faces = vertex_normals(
                self, options.weighting, options.crease_angle, options.recompute
            )
            for array in (positions, normals, faces):
                if array.flags.writeable:
                    array.flags.writeable = False
            return VertexNormals(positions, normals, faces)

        return _vertex_normals.get_or_make(key, make, lambda v: v.nbytes)

    def describe(self) -> dict[str, Any]:
        """What ``facet info FILE`` and ``GET /v1/meshes/{hash}`` show: counts, hash, the parts with
        their materials as the file gives them (None: the scene's value is used), notes."""
        parts = []
        if self.materials is not None:
            counts = np.bincount(self.materials.face_parts, minlength=len(self.materials.parts))
            colored = self.materials.corner_colors is not None
            for index, (part, count) in enumerate(zip(self.materials.parts, counts, strict=True)):
                fields = {k: v for k, v in asdict(part).items() if k != "name"}
                texture = self.materials.texture_of(index)
                if texture is not None:
                    fields["texture"] = f"{texture.name} ({texture.width}×{texture.height})"
                parts.append({"name": part.name, "triangles": int(count), "corner_colors": colored, **fields})
        return {
            "name": self.name, "hash": self.content_hash, "triangles": self.triangle_count,
            "vertices": int(len(self.vertices)), "closed": self.closed, "parts": parts,
            "notes": list(self.notes),
        }

    @property
    def nbytes(self) -> int:
        """Bytes held by the arrays (for caches bounded by bytes)."""
        held = sum(a.nbytes for a in (self.vertices, self.faces, self.normals) if a is not None)
        return held + (self.materials.nbytes() if self.materials is not None else 0)


def validate_arrays(v: np.ndarray, f: np.ndarray, max_triangles: int) -> None:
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


def unit_normals(n: np.ndarray | None, count: int) -> np.ndarray | None:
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


def build_mesh(
    name: str,
    v: np.ndarray,
    f: np.ndarray,
    normals: np.ndarray | None,
    digest: str,
    materials: MeshMaterials | None = None,
    notes: tuple[str, ...] = (),
) -> Mesh:
    """Normalise validated arrays (file units) into a Mesh whose content hash is ``digest``."""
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
        materials=materials,
        notes=notes,
    )


def mesh_from_arrays(
    vertices: Any,
    faces: Any,
    name: str = "arrays",
    normals: Any = None,
    *,
    max_triangles: int = MAX_TRIANGLES,
    parts: tuple[FileMaterial, ...] = (),
    face_parts: Any = None,
    corner_colors: Any = None,
    corner_uvs: Any = None,
    textures: tuple[Texture | None, ...] = (),
) -> Mesh:
    """A Mesh from arrays (validated and normalised like a file; vertices are not merged), with
    optional per-part materials (``parts``, ``face_parts`` (F,), ``corner_colors`` (F, 3, 3) linear,
    ``corner_uvs`` (F, 3, 2) with ``textures`` per part: app/mesh/texture.py). content_hash: the
    framed float64 vertex, int64 face (and normal, material, texture) arrays (app/mesh/content_hash.py)."""
    try:
        v = np.ascontiguousarray(vertices, dtype=np.float64)
        f = np.asarray(faces)
        integral = f.dtype.kind in "iu" or bool(np.all(np.isfinite(f) & (f == np.round(f))))
    except (TypeError, ValueError, OverflowError) as exc:
        raise MeshError("vertices and faces must be numeric arrays") from exc
    if not integral:
        raise MeshError("face indices must be integers")
    f = np.array(f, dtype=np.int64)  # a copy: the Mesh freezes its arrays
    validate_arrays(v, f, max_triangles)
    n = None
    if normals is not None:
        n = unit_normals(np.asarray(normals, dtype=np.float64), len(v))
        if n is None:
            raise MeshError("normals must be finite, non-zero and one per vertex")
    materials = validate_materials(tuple(parts), face_parts, corner_colors, len(f), corner_uvs, textures)
    if materials is None:
        digest = arrays_digest([v, f, n, None, None, None], None)
    else:
        slots = [v, f, n, materials.face_parts, materials.corner_colors, materials.corner_uvs]
        described = repr(materials.parts)
        if materials.textured:  # each texture by its own digest and sampler
            described += repr([(t.digest, t.sampler) if t else None for t in materials.textures])
        digest = arrays_digest(slots, described)
    return build_mesh(name, v, f, n, digest, materials)
