"""The expat handlers that collect a 3MF model part (app/mesh/threemf.py assembles the build):
objects with their vertices, triangles, triangle properties and components; property groups;
build items. Values are converted per batch of strings (app/mesh/threemf_package.py parses them
strictly); counts are bounded while parsing."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.common.errors import MeshError
from app.mesh import threemf_package as safe
from app.mesh.parsed import FileMaterial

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
MAX_OTHER_ELEMENTS = 100_000  # besides vertices and triangles: plus 4 per allowed triangle (colours)
BATCH = 65_536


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


class ModelReader:
    """expat handlers that collect the model part (``bind``), for a subclass to assemble."""

    def __init__(self, max_triangles: int, root_part: str):
        self.max_triangles, self.root_part = max_triangles, root_part
        self.part = root_part  # the model part being read (``read_from``)
        self.keys_of: dict[tuple[str, int], int] = {}  # (part, id) of another part -> key (negative)
        self.wanted: dict[str, None] = {}  # parts that components name, in order of first mention
        self.names: dict[int, tuple[str, int]] = {}  # key -> (part, id in it), for messages and metadata
        self.slicer: dict[int, FileMaterial] = {}  # object key -> its slicer colour (threemf_slicer.py)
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
        self.others = 0  # elements other than vertices and triangles (colours, metadata, unknown)
        self.max_others = MAX_OTHER_ELEMENTS + 4 * max_triangles

    def key(self, part: str, rid: int) -> int:
        """The key of resource ``rid`` of ``part``: its id in the root part, a negative number in
        another (ids are per part: the production extension)."""
        if part == self.root_part:
            return rid
        if (part, rid) not in self.keys_of:
            self.keys_of[(part, rid)] = -1 - len(self.keys_of)
            self.names[self.keys_of[(part, rid)]] = (part, rid)
        return self.keys_of[(part, rid)]

    def read_from(self, part: str, parser: Any) -> None:
        """Read another model part (one a component names) into the same objects and groups."""
        self.part, self.root = part, False
        self.bind(parser)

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
            else:
                self._other()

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
            else:
                self._other()

        def section_end(tag: str) -> None:
            if tag == self.section:
                self._flush()
                parser.StartElementHandler, parser.EndElementHandler = self.start, self.end

        self.parser, self.section_end = parser, section_end
        self.sections = {_VERTICES: vertex, _TRIANGLES: triangle}
        parser.StartElementHandler, parser.EndElementHandler = self.start, self.end
        parser.StartNamespaceDeclHandler = self.namespace

    def start(self, tag: str, a: dict[str, str]) -> None:
        self._other()
        try:
            self._element(tag, a)
        except KeyError as exc:
            raise MeshError(_missing(tag, exc)) from None

    def _other(self) -> None:
        self.others += 1
        if self.others > self.max_others:
            raise MeshError(f"the 3MF model part has more than {self.max_others} elements besides vertices "
                            "and triangles, over the limit", 413)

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
            pid = self.key(self.part, safe.integer(a["pid"], "pid", 1)) if "pid" in a else -1
            pindex = safe.integer(a.get("pindex", "0"), "pindex")
            self.obj = self.objects[oid] = _Object(oid, kind, pid, pindex)
        elif tag in self.sections:
            if self.obj is None:
                raise MeshError(f"a 3MF <{tag.rpartition('}')[2]}> is outside an object")
            self.section = tag
            self.parser.StartElementHandler = self.sections[tag]
            self.parser.EndElementHandler = self.section_end
        elif tag == CORE + "component" or tag == CORE + "item":
            path = a.get(PRODUCTION + "path")
            part = self.part if path is None else safe.referenced_part(path)
            oid = self.key(part, safe.integer(a["objectid"], "objectid", 1))
            if part != self.part and part != self.root_part:
                self.wanted.setdefault(part)
            if tag == CORE + "item":
                if self.part == self.root_part:  # the build of another part is not the package's
                    self.items.append((oid, safe.transform(a.get("transform"))))
            elif self.obj is None:
                raise MeshError("a 3MF <component> is outside an object")
            else:
                self.obj.components.append((oid, safe.transform(a.get("transform"))))
        elif tag in _GROUPS:
            self.group = self.groups[self._new_id(a["id"])] = _Group(_GROUPS[tag])
            if _GROUPS[tag] not in ("base", "color"):
                self.notes[_GROUPS[tag]] = None
        elif tag in _ENTRIES:
            kind, attribute = _ENTRIES[tag]
            if self.group is None or self.group.kind != kind:
                raise MeshError(f"a 3MF <{tag.rpartition('}')[2]}> is outside its group")
            color, alpha = safe.srgb_color(a[attribute])
            self.group.colors.append(color)
            self.group.names.append(a.get("name", f"material {len(self.group.names)}"))
            if alpha:
                self.notes["alpha is ignored"] = None

    def _new_id(self, text: str) -> int:
        rid = safe.integer(text, "resource id", 1)
        key = self.key(self.part, rid)
        if key in self.objects or key in self.groups:
            raise MeshError(f"the 3MF defines resource id {rid} twice")
        return key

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
            obj.vertices.append(safe.numbers(self.vs, float, "vertex coordinate").reshape(-1, 3))
            self.vs.clear()
        if n:
            self.n_triangles += n
            if self.n_triangles > self.max_triangles:
                raise MeshError(f"the 3MF has more than {self.max_triangles} triangles, the limit", 413)
            obj.faces.append(safe.numbers(self.ts, int, "triangle vertex index").reshape(-1, 3))
            obj.n_faces = self.n_faces = obj.n_faces + n
            self.ts.clear()
        if self.px:
            values = safe.numbers(self.pv, int, "triangle property").reshape(-1, 4)
            if (values < -1).any():
                raise MeshError(f"3MF object id {obj.id} has a negative triangle property")
            if self.part != self.root_part:  # property group ids are the part's own
                values[:, 0] = [self.key(self.part, int(g)) if g > 0 else g for g in values[:, 0]]
            obj.props.append(np.column_stack([np.array(self.px, dtype=np.int64), values]))
            self.px.clear()
            self.pv.clear()

