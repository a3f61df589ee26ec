"""Read a 3MF file (core spec 1.x, the materials extension's colour groups) into a ``ParsedMesh``.

Geometry: the meshes of the drawn objects (type "model" or "surface"; supports and "other" are
skipped, with a note) that the <build> places, through <components> (at most ``MAX_DEPTH`` deep, no
cycles, at most ``MAX_INSTANCES`` placements, counted before expanding). A transform "m00 m01 m02
m10 m11 m12 m20 m21 m22 m30 m31 m32" acts on row vectors, [x y z 1]·M: in column form A = M[:3].T,
t = M[3] (as trimesh reads it); a component's transform applies first, then its parent's, then the
item's. A mirroring placement (negative determinant) has its winding reversed, so the shape keeps
the sign of its volume (§3.3).
The root model part is the StartPart of _rels/.rels, else 3D/3dmodel.model. A component may name an
object in another model part of the package (production extension ``p:path``, as Bambu Studio,
OrcaSlicer and PrusaSlicer 2.6+ write one part per object): each part is read once, under the same
XML and size bounds, its ids its own; a path that is not an absolute part name inside the package
(``..``, a scheme, a backslash) is a 422, and so is a part the package does not hold. Only the root
part's <build> is drawn. Slicer colours (app/mesh/threemf_slicer.py) apply to objects that have no
3MF material of their own.

Materials: each <basematerials> entry used is one part (its name; displaycolor sRGB -> linear).
Triangles coloured from a <m:colorgroup> share a part "colors" (diffuse white) and their corner
colours (p1, p2, p3; p2/p3 default to p1) are ``corner_colors``. A triangle's pid/p1 override its
object's pid/pindex; without p1 the object's property applies; base materials use p1 for the whole
triangle (§4.1.4.1). Triangles without a property share a part "scene" whose fields are None; if no
drawn triangle has one, ``parts=()``. Alpha is ignored; texture groups, composite materials and
multiproperties are not sampled: those triangles take their object's base material or colour, if it
has one (each noted in ``notes``).

The parser's measured alternatives and what trimesh's own 3MF loader does with hostile
files: docs/formats.md.
"""

from __future__ import annotations

import functools

import numpy as np

from app.common.errors import MeshError
from app.mesh import threemf_package as safe
from app.mesh.parsed import FileMaterial, ParsedMesh
from app.mesh.threemf_reader import DRAWN_TYPES, MAX_DEPTH, MAX_INSTANCES, ModelReader, _Group, _Object
from app.mesh.threemf_slicer import slicer_materials

MAX_MODEL_PARTS = 1024  # model parts of one package (the production extension: one per object)


def read_3mf(data: bytes, max_triangles: int) -> ParsedMesh:
    """The triangles and materials of a 3MF package; MeshError (4xx) for anything unreadable."""
    package, model = safe.open_package(data, max_triangles)
    reader = _Build(max_triangles, safe.part_name(model.filename))
    cap = safe.model_cap(max_triangles)
    safe.parse_xml(safe.read_part(package, model, cap), "model part", reader.bind)
    done = {reader.root_part}
    while pending := [part for part in reader.wanted if part not in done]:
        if len(done) >= MAX_MODEL_PARTS:
            raise MeshError(f"the 3MF components name more than {MAX_MODEL_PARTS} model parts", 413)
        part = pending[0]
        done.add(part)
        info = safe.find_part(package, part)
        read = functools.partial(reader.read_from, part)
        safe.parse_xml(safe.read_part(package, info, cap), "model part", read)
    reader.slicer = slicer_materials(package, reader)
    return reader.result()



class _Build(ModelReader):
    """The collected model part assembled: placements, transforms, parts and corner colours."""

    def result(self) -> ParsedMesh:
        memo: dict[int, tuple[int, int, int]] = {}
        totals = [self._count(oid, set(), memo) for oid, _ in self.items]
        triangles, instances = sum(t[0] for t in totals), sum(t[1] for t in totals)
        if triangles > self.max_triangles:
            raise MeshError(f"the 3MF build places {triangles} triangles (instances included), more than "
                            f"the limit of {self.max_triangles}", 413)
        if instances > MAX_INSTANCES:
            raise MeshError(f"the 3MF build places {instances} objects (components included), over the "
                            f"limit of {MAX_INSTANCES}", 413)
        placed: list[tuple[_Object, np.ndarray]] = []
        for oid, matrix in self.items:
            self._place(oid, matrix, placed)
        if not placed:
            raise MeshError("the 3MF build places no triangles")
        self.keys: dict[tuple[object, object], int] = {}
        self.parts: list[FileMaterial] = []
        meshes: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]] = {}
        vertices, faces, keys, corners, offset = [], [], [], [], 0
        for obj, matrix in placed:
            if obj.id not in meshes:
                meshes[obj.id] = self._mesh(obj)
            v, f, k, c = meshes[obj.id]
            a = matrix[:3, :3]
            order = [0, 2, 1] if np.linalg.det(a) < 0 else [0, 1, 2]  # a mirror keeps the volume's sign
            vertices.append(v @ a.T + matrix[:3, 3])
            faces.append(f[:, order] + offset)
            keys.append(k)
            corners.append(None if c is None else c[:, order])
            offset += len(v)
        mesh = ParsedMesh(np.concatenate(vertices), np.concatenate(faces), notes=list(self.notes))
        if not np.isfinite(mesh.vertices).all():
            raise MeshError("the 3MF transforms take vertices out of floating-point range")
        if self.parts != [FileMaterial("scene")]:
            mesh.parts, mesh.face_parts = tuple(self.parts), np.concatenate(keys).astype(np.int32)
            if any(c is not None for c in corners):
                mesh.corner_colors = np.concatenate([np.ones((len(k), 3, 3), np.float32) if c is None else c
                                                     for k, c in zip(keys, corners, strict=True)])
        return mesh

    def _count(self, oid: int, path: set[int], memo: dict[int, tuple[int, int, int]]) -> tuple[int, int, int]:
        """(triangles, objects, height) that object ``oid`` places, checking references and cycles."""
        if oid in memo:
            return memo[oid]
        obj = self.objects.get(oid)
        if obj is None:
            raise MeshError(f"the 3MF build or a component refers to object id {oid}, which the model "
                            "does not define")
        if oid in path:
            raise MeshError(f"the 3MF components form a cycle through object id {oid}")
        if len(path) > MAX_DEPTH:
            raise MeshError(f"the 3MF components nest more than {MAX_DEPTH} deep", 413)
        drawn = obj.type in DRAWN_TYPES and obj.n_faces > 0
        if obj.n_faces and not drawn:
            self.notes[f"{obj.type} objects are not drawn"] = None
        total = (obj.n_faces if drawn else 0, 1, 0)
        path.add(oid)
        for cid, _ in obj.components:
            t, n, h = self._count(cid, path, memo)
            total = (total[0] + t, total[1] + n, max(total[2], h + 1))
        path.discard(oid)
        if total[2] > MAX_DEPTH:
            raise MeshError(f"the 3MF components nest more than {MAX_DEPTH} deep", 413)
        memo[oid] = total
        return total

    def _place(self, oid: int, matrix: np.ndarray, placed: list[tuple[_Object, np.ndarray]]) -> None:
        obj = self.objects[oid]
        if obj.type in DRAWN_TYPES and obj.n_faces > 0:
            placed.append((obj, matrix))
        for cid, local in obj.components:
            self._place(cid, matrix @ local, placed)  # the component's transform acts first

    def _mesh(self, obj: _Object) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """An object's vertices, checked faces, part per face and corner colours (or None)."""
        v = np.concatenate(obj.vertices) if obj.vertices else np.empty((0, 3))
        f = np.concatenate(obj.faces)
        bad = (f < 0) | (f >= len(v))
        if bad.any():
            i = int(np.argmax(bad.any(axis=1)))
            raise MeshError(f"triangle {i} of 3MF object id {obj.id} refers to vertex {f[bad][0]}; the "
                            f"object has {len(v)} vertices")
        pid = np.full(len(f), obj.pid)
        p = np.full((len(f), 3), obj.pindex)
        if obj.props:
            props = np.concatenate(obj.props)
            own = props[props[:, 2] >= 0]  # without p1 the object's property applies
            rows, p1 = own[:, 0], own[:, 2]
            pid[rows] = np.where(own[:, 1] >= 0, own[:, 1], obj.pid)
            p[rows] = np.column_stack([p1, np.where(own[:, 3] >= 0, own[:, 3], p1),
                                       np.where(own[:, 4] >= 0, own[:, 4], p1)])
        fallback = self._group(obj.pid, obj)
        if fallback is not None and fallback.kind not in ("base", "color"):
            fallback = None
        for g in np.unique(pid):
            group = self._group(int(g), obj)
            if group is not None and group.kind not in ("base", "color"):  # not read: the object's own
                mask = pid == g
                pid[mask], p[mask] = (obj.pid, obj.pindex) if fallback else (-1, 0)
        keys, corners = np.empty(len(f), np.int32), None
        for g in np.unique(pid):
            mask, group = pid == g, self._group(int(g), obj)
            if group is None:  # the slicer's colour of the object, else the scene's
                material = self.slicer.get(obj.id, FileMaterial("scene"))
                keys[mask] = self._key(("slicer", material), material)
                continue
            used = p[mask] if group.kind == "color" else p[mask][:, :1]
            if used.max() >= len(group.colors):
                raise MeshError(f"a triangle of 3MF object id {obj.id} uses entry {used.max()} of property "
                                f"group id {g}, which has {len(group.colors)}")
            if group.kind == "color":
                corners = np.ones((len(f), 3, 3), np.float32) if corners is None else corners
                corners[mask] = np.array(group.colors, np.float32)[used]
                keys[mask] = self._key((0, 0), FileMaterial("colors", (1.0, 1.0, 1.0)))
            else:
                entries, inverse = np.unique(used[:, 0], return_inverse=True)
                table = [self._key((int(g), int(e)), FileMaterial(group.names[e], group.colors[e]))
                         for e in entries]
                keys[mask] = np.array(table, np.int32)[inverse.ravel()]
        return v, f, keys, corners

    def _group(self, pid: int, obj: _Object) -> _Group | None:
        if pid < 0:
            return None
        if pid not in self.groups:
            raise MeshError(f"3MF object id {obj.id} refers to property group id {pid}, which the model "
                            "does not define")
        return self.groups[pid]

    def _key(self, key: tuple[object, object], material: FileMaterial) -> int:
        if key not in self.keys:
            self.keys[key] = len(self.parts)
            self.parts.append(material)
        return self.keys[key]
