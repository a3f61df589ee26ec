"""Read a 3MF file (3MF core 1.x + the materials extension's colour groups) into a ``ParsedMesh``.

Geometry: the mesh of every drawn object (type "model" or "surface"; "support", "solidsupport" and
"other" objects are skipped with a note) that the <build> places, through <components> (nested at
most ``MAX_DEPTH`` deep, no cycles, at most ``MAX_INSTANCES`` meshes placed), each with its
transforms applied: 3MF's row-major "m00 m01 m02 m10 m11 m12 m20 m21 m22 m30 m31 m32" acts on row
vectors, [x y z 1]·M, so the column form is A = M[:3].T, t = M[3] (as trimesh reads it); a component's
transform comes first, then its parent's, then the item's. Where the combined transform mirrors
(negative determinant) the winding is reversed, so the shape keeps the sign of its volume (core
spec §3.3). Only the root model part is read (the StartPart of _rels/.rels, else 3D/3dmodel.model):
an item or component that names another part (production extension ``p:path``) is refused (422).

Materials: each <basematerials> entry used becomes one part (its name, its displaycolor converted
from sRGB to linear); triangles coloured from a <m:colorgroup> share one part "colors" with a white
diffuse colour, their per-corner colours (p1, p2, p3; p2 and p3 default to p1) go to
``corner_colors`` and give Od. A triangle's pid/p1 override its object's pid/pindex; without p1 the
object's property applies (core spec §4.1.4.1); base materials use p1 for the whole triangle.
Triangles without a property share a part "scene" whose fields are None (the scene's material).
A file whose drawn triangles have no property at all gives ``parts=()``. Alpha is ignored, and
texture groups, composite materials and multiproperties are not sampled: such triangles take their
object's property, if that is a base material or colour, else none (each noted in ``notes``).

Untrusted input (app/mesh/threemf_package.py): the ZIP is judged from its directory before
anything is inflated, the model part is streamed through a capped read into defusedxml-guarded
expat (DTDs refused), and triangles are counted while parsing: the parse stops (413) as soon as one
more than ``max_triangles`` has been read. Coordinates, indices, transforms and colours that do not
parse, non-finite numbers, indices out of range, unknown references and component cycles are 422s.

Parser, measured on a 1M-triangle model (501k vertices, 72 MB of XML, 11 MB deflated; CPython 3.11,
expat 2.5, lxml 6.2.1/libxml2 2.14.6, this 2-core machine), inflating + parsing + numpy conversion:
expat with defusedxml's refusal handlers and our element handlers 2.1-2.3 s (chosen: defusedxml is
small and pure Python, lxml is not a dependency); defusedxml's DefusedXMLParser with a target
3.4 s; lxml XMLParser(target=..., resolve_entities=False, no_network=True) 2.2 s; lxml XMLPullParser
events with element clearing 5.9 s; defusedxml iterparse 6.7 s. Attribute strings are collected
per 65,536 elements and converted with numpy, so memory stays bounded by the arrays themselves.

trimesh's own 3MF loader (trimesh 5.2.5, lxml iterparse with resolve_entities=False,
no_network=True, load_dtd=False), probed in subprocesses with RLIMIT_AS = 1 GiB, a timeout and
strace: an external general or parameter entity (SYSTEM "file:///...") is not resolved and the file
is not opened; internal entities ARE expanded inside attribute values (``x="&five;"`` read as 5);
a billion-laughs document (in text or in an attribute) is stopped only by libxml2's own
entity-amplification limit (XMLSyntaxError "Maximum entity amplification factor exceeded"), so it
depends on the libxml2 version, not on trimesh's options. And it inflates every ZIP entry into
memory: a 2 MB package holding a 2 GiB run of zeros died with MemoryError at the 1 GiB limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.common.errors import MeshError
from app.mesh.parsed import FileMaterial, ParsedMesh
from app.mesh.threemf_package import (
    integer,
    model_cap,
    numbers,
    open_package,
    parse_xml,
    part_name,
    read_part,
    srgb_color,
    transform,
)

CORE = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02}"
MATERIAL = "http://schemas.microsoft.com/3dmanufacturing/material/2015/02}"
PRODUCTION = "http://schemas.microsoft.com/3dmanufacturing/production/2015/06}"
_VERTEX, _TRIANGLE = CORE + "vertex", CORE + "triangle"
_VERTICES, _TRIANGLES = CORE + "vertices", CORE + "triangles"
_GROUPS = {CORE + "basematerials": "base", MATERIAL + "colorgroup": "color",
           MATERIAL + "texture2dgroup": "textures are not sampled",
           MATERIAL + "compositematerials": "composite materials are not read",
           MATERIAL + "multiproperties": "multiproperties are not read"}
_ENTRIES = {CORE + "base": ("base", "displaycolor"), MATERIAL + "color": ("color", "color")}
OBJECT_TYPES = ("model", "solidsupport", "support", "surface", "other")
DRAWN_TYPES = ("model", "surface")
MAX_DEPTH = 32
MAX_INSTANCES = 10_000
BATCH = 65_536


def read_3mf(data: bytes, max_triangles: int) -> ParsedMesh:
    """The triangles and materials of a 3MF package; MeshError (4xx) for anything unreadable."""
    package, model = open_package(data, max_triangles)
    reader = _Reader(max_triangles, part_name(model.filename))
    parse_xml(read_part(package, model, model_cap(max_triangles)), "model part", reader.bind)
    return reader.result()


@dataclass
class _Object:
    id: int
    type: str
    pid: int  # -1: none
    pindex: int
    vertices: list[np.ndarray] = field(default_factory=list)
    faces: list[np.ndarray] = field(default_factory=list)
    props: list[np.ndarray] = field(default_factory=list)  # (k, 5): triangle, pid, p1, p2, p3 (-1: none)
    components: list[tuple[int, np.ndarray]] = field(default_factory=list)
    n_faces: int = 0


@dataclass
class _Group:
    kind: str  # "base", "color", or the note for a group that is not read
    names: list[str] = field(default_factory=list)
    colors: list[tuple[float, float, float]] = field(default_factory=list)


def _missing(tag: str, exc: KeyError) -> str:
    return f"a 3MF <{tag.rpartition('}')[2]}> element lacks its required {exc.args[0]!r} attribute"


class _Reader:
    """expat handlers that collect the model part, then ``result()`` assembles the build."""

    def __init__(self, max_triangles: int, root_part: str):
        self.max_triangles, self.root_part = max_triangles, root_part
        self.objects: dict[int, _Object] = {}
        self.groups: dict[int, _Group] = {}
        self.items: list[tuple[int, np.ndarray]] = []
        self.notes: dict[str, None] = {}
        self.obj: _Object | None = None
        self.group: _Group | None = None
        self.section: str | None = None  # the <vertices> or <triangles> being read
        self.n_faces = 0  # of self.obj, flushed
        self.vs: list[str] = []  # pending attribute strings, converted per batch
        self.ts: list[str] = []
        self.px: list[int] = []
        self.pv: list[str] = []
        self.n_triangles = self.n_vertices = 0
        self.batch = min(BATCH, max_triangles + 1)  # a flush past the limit is the 413
        self.root = False
        self.prefixes: dict[str, str] = {}

    def namespace(self, prefix: str | None, uri: str) -> None:
        self.prefixes[prefix or ""] = uri

    def bind(self, parser: Any) -> None:
        """Install the handlers; inside <vertices> and <triangles> lean ones take over (the hot path)."""
        vs, ts, px, pv = self.vs, self.ts, self.px, self.pv  # cleared, never rebound, by _flush
        v_limit, t_limit = 3 * BATCH, 3 * self.batch

        def vertex(tag: str, a: dict[str, str]) -> None:
            if tag == _VERTEX:
                try:
                    vs.extend((a["x"], a["y"], a["z"]))
                except KeyError as exc:
                    raise MeshError(_missing(tag, exc)) from None
                if len(vs) >= v_limit:
                    self._flush()

        def triangle(tag: str, a: dict[str, str]) -> None:
            if tag == _TRIANGLE:
                try:
                    ts.extend((a["v1"], a["v2"], a["v3"]))
                except KeyError as exc:
                    raise MeshError(_missing(tag, exc)) from None
                if len(a) > 3 and ("p1" in a or "pid" in a):
                    px.append(self.n_faces + len(ts) // 3 - 1)
                    get = a.get
                    pv.extend((get("pid", "-1"), get("p1", "-1"), get("p2", "-1"), get("p3", "-1")))
                if len(ts) >= t_limit:
                    self._flush()

        def section_end(tag: str) -> None:
            if tag == self.section:
                self._flush()
                parser.StartElementHandler, parser.EndElementHandler = self.start, self.end

        self.parser, self.section_end = parser, section_end
        self.sections = {_VERTICES: vertex, _TRIANGLES: triangle}
        parser.StartElementHandler, parser.EndElementHandler = self.start, self.end
        parser.StartNamespaceDeclHandler = self.namespace

    def start(self, tag: str, a: dict[str, str]) -> None:
        try:
            self._element(tag, a)
        except KeyError as exc:
            raise MeshError(_missing(tag, exc)) from None

    def _element(self, tag: str, a: dict[str, str]) -> None:
        if not self.root:
            if tag != CORE + "model":
                raise MeshError(f"the 3MF model part's root is <{tag[-60:]}>, not a 3MF core <model>")
            self.root = True
            known = {CORE[:-1], MATERIAL[:-1], PRODUCTION[:-1]}
            for prefix in a.get("requiredextensions", "").split():
                if self.prefixes.get(prefix) not in known:
                    self.notes[f"the file requires the extension {prefix!r}, which is not read"] = None
        elif tag == CORE + "object":
            oid = self._new_id(a["id"])
            kind = a.get("type", "model")
            if kind not in OBJECT_TYPES:
                raise MeshError(f"3MF object id {oid} has type {kind[:30]!r}, not one of {OBJECT_TYPES}")
            pid = integer(a["pid"], "pid", 1) if "pid" in a else -1
            self.obj = self.objects[oid] = _Object(oid, kind, pid, integer(a.get("pindex", "0"), "pindex"))
        elif tag in self.sections:
            if self.obj is None:
                raise MeshError(f"a 3MF <{tag.rpartition('}')[2]}> is outside an object")
            self.section = tag
            self.parser.StartElementHandler = self.sections[tag]
            self.parser.EndElementHandler = self.section_end
        elif tag == CORE + "component" or tag == CORE + "item":
            oid = integer(a["objectid"], "objectid", 1)
            path = a.get(PRODUCTION + "path")
            if path is not None and part_name(path) != self.root_part:
                raise MeshError(f"the 3MF refers to object {oid} in another model part ({path[:80]!r}, the "
                                "production extension); only the root model part is read")
            if tag == CORE + "item":
                self.items.append((oid, transform(a.get("transform"))))
            elif self.obj is None:
                raise MeshError("a 3MF <component> is outside an object")
            else:
                self.obj.components.append((oid, transform(a.get("transform"))))
        elif tag in _GROUPS:
            self.group = self.groups[self._new_id(a["id"])] = _Group(_GROUPS[tag])
            if _GROUPS[tag] not in ("base", "color"):
                self.notes[_GROUPS[tag]] = None
        elif tag in _ENTRIES:
            kind, attribute = _ENTRIES[tag]
            if self.group is None or self.group.kind != kind:
                raise MeshError(f"a 3MF <{tag.rpartition('}')[2]}> is outside its group")
            color, alpha = srgb_color(a[attribute])
            self.group.colors.append(color)
            self.group.names.append(a.get("name", f"material {len(self.group.names)}"))
            if alpha:
                self.notes["alpha is ignored"] = None

    def _new_id(self, text: str) -> int:
        rid = integer(text, "resource id", 1)
        if rid in self.objects or rid in self.groups:
            raise MeshError(f"the 3MF defines resource id {rid} twice")
        return rid

    def end(self, tag: str) -> None:
        if tag == CORE + "object":
            self.obj, self.n_faces = None, 0
        elif tag in _GROUPS:
            self.group = None

    def _flush(self) -> None:
        if self.obj is None:
            return
        obj, n = self.obj, len(self.ts) // 3
        if self.vs:
            self.n_vertices += len(self.vs) // 3
            if self.n_vertices > 3 * self.max_triangles + 3:
                raise MeshError(f"the 3MF has more than {3 * self.max_triangles + 3} vertices, over 3 per "
                                f"triangle of the limit of {self.max_triangles}", 413)
            obj.vertices.append(numbers(self.vs, float, "vertex coordinate").reshape(-1, 3))
            self.vs.clear()
        if n:
            self.n_triangles += n
            if self.n_triangles > self.max_triangles:
                raise MeshError(f"the 3MF has more than {self.max_triangles} triangles, the limit", 413)
            obj.faces.append(numbers(self.ts, int, "triangle vertex index").reshape(-1, 3))
            obj.n_faces = self.n_faces = obj.n_faces + n
            self.ts.clear()
        if self.px:
            values = numbers(self.pv, int, "triangle property").reshape(-1, 4)
            if (values < -1).any():
                raise MeshError(f"3MF object id {obj.id} has a negative triangle property")
            obj.props.append(np.column_stack([np.array(self.px, dtype=np.int64), values]))
            self.px.clear()
            self.pv.clear()

    # ------------------------------------------------------------------------------ the build

    def result(self) -> ParsedMesh:
        memo: dict[int, tuple[int, int, int]] = {}
        totals = [self._count(oid, set(), memo) for oid, _ in self.items]
        triangles, instances = sum(t[0] for t in totals), sum(t[1] for t in totals)
        if triangles > self.max_triangles:
            raise MeshError(f"the 3MF build places {triangles} triangles (instances included), more than "
                            f"the limit of {self.max_triangles}", 413)
        if instances > MAX_INSTANCES:
            raise MeshError(f"the 3MF build places {instances} meshes, over the limit of {MAX_INSTANCES}",
                            413)
        placed: list[tuple[_Object, np.ndarray]] = []
        for oid, matrix in self.items:
            self._place(oid, matrix, placed)
        if not placed:
            raise MeshError("the 3MF build places no triangles")
        self.keys: dict[tuple[int, int], int] = {}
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
        """(triangles, meshes, height) that object ``oid`` places, checking references and cycles."""
        if oid in memo:
            return memo[oid]
        obj = self.objects.get(oid)
        if obj is None:
            raise MeshError(f"the 3MF build or a component refers to object id {oid}, which the model "
                            "does not define")
        if oid in path:
            raise MeshError(f"the 3MF components form a cycle through object id {oid}")
        drawn = obj.type in DRAWN_TYPES and obj.n_faces > 0
        if obj.n_faces and not drawn:
            self.notes[f"{obj.type} objects are not drawn"] = None
        total = (obj.n_faces, 1, 0) if drawn else (0, 0, 0)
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
        for cid, transform in obj.components:
            self._place(cid, matrix @ transform, placed)  # the component's transform acts first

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
            if group is None:
                keys[mask] = self._key((-1, 0), FileMaterial("scene"))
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

    def _key(self, key: tuple[int, int], material: FileMaterial) -> int:
        if key not in self.keys:
            self.keys[key] = len(self.parts)
            self.parts.append(material)
        return self.keys[key]
