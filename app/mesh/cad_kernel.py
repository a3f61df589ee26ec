"""OpenCascade's side of the CAD reader: STEP, IGES and BREP bytes -> triangles with the normals
OpenCascade computes and the faces' XCAF colours and names. It runs only inside the bounded child
of app/mesh/cad.py (never in a worker or the CLI's own process) and imports ``OCP``
(``cadquery-ocp-novtk``, the ``facet[cad]`` extra) on first use.

Tessellation (``BRepMesh_IncrementalMesh``): linear deflection ``LINEAR_DEFLECTION`` x the largest
extent of the shapes' bounding box (OpenCascade's Prs3d default ratio, so a 1 mm part and a 10 m
part get the same look), angular deflection ``ANGULAR_DEFLECTION`` radians (the same for any size).

Styles: OpenCascade's own document explorer (``XCAFPrs_DocumentExplorer``, the one its glTF writer
uses) walks the assembly tree to each leaf instance with its placement and its style inherited
from the assemblies and instances above it; ``RWMesh_FaceIterator`` then gives each face of that
instance its own colour where the file sets one on the face (a face's colour wins over its
instance's, an instance's over its shape's, a shape's over its assembly's). A part is one
(instance name, surface colour) pair; a BREP file has no styles (one part, no colour).
"""

from __future__ import annotations

import io
import os
from typing import Any

import numpy as np
from OCP.Bnd import Bnd_Box
from OCP.BRep import BRep_Builder
from OCP.BRepBndLib import BRepBndLib
from OCP.BRepMesh import BRepMesh_IncrementalMesh
from OCP.BRepTools import BRepTools
from OCP.collections import Sequence_TDF_Label
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.IGESCAFControl import IGESCAFControl_Reader
from OCP.Message import Message, Message_Gravity
from OCP.RWMesh import RWMesh_FaceIterator
from OCP.STEPCAFControl import STEPCAFControl_Reader
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TDocStd import TDocStd_Document
from OCP.TopoDS import TopoDS_Shape
from OCP.XCAFDoc import XCAFDoc_DocumentTool, XCAFDoc_ShapeTool
from OCP.XCAFPrs import XCAFPrs_DocumentExplorer, XCAFPrs_DocumentExplorerFlags_OnlyLeafNodes

from app.common.errors import MeshError

LINEAR_DEFLECTION = 0.004  # x the largest bounding-box extent (OpenCascade's Prs3d deviation coefficient)
ANGULAR_DEFLECTION = 0.5  # radians (~28.6 degrees): BRepMesh's and cascadio's default

for _printer in Message.DefaultMessenger_s().Printers():  # OpenCascade reports progress on stdout
    _printer.SetTraceLevel(Message_Gravity.Message_Fail)


class _Collected:
    """Triangles gathered face by face, bounded by ``max_triangles`` while they are gathered."""

    def __init__(self, max_triangles: int):
        self.max_triangles = max_triangles
        self.points: list[tuple[float, float, float]] = []
        self.normals: list[tuple[float, float, float]] = []
        self.faces: list[np.ndarray] = []
        self.face_parts: list[np.ndarray] = []
        self.count = 0
        self.parts: dict[tuple[str, tuple[float, float, float] | None], int] = {}

    def part(self, name: str, color: tuple[float, float, float] | None) -> int:
        return self.parts.setdefault((name, color), len(self.parts))

    def add_face(self, faces: Any, part: int) -> None:
        """One face's triangulation (an ``RWMesh_FaceIterator`` positioned on it), in world space,
        oriented as the face is (one call per node and per triangle: the hot loop)."""
        count = faces.NbTriangles()
        self.count += count
        if self.count > self.max_triangles:
            raise MeshError(f"the CAD model tessellates to more than the limit of {self.max_triangles} "
                            "triangles", 413)
        nodes = range(faces.NodeLower(), faces.NodeUpper() + 1)
        base = len(self.points) - faces.NodeLower()
        node, normal, triangle = faces.NodeTransformed, faces.NormalTransformed, faces.TriangleOriented
        self.points.extend([node(i).Coord() for i in nodes])
        if faces.HasNormals():
            self.normals.extend([normal(i).Coord() for i in nodes])
        else:
            self.normals.extend([(0.0, 0.0, 0.0)] * len(nodes))
        corners = [triangle(i).Get() for i in range(faces.ElemLower(), faces.ElemUpper() + 1)]
        self.faces.append(np.asarray(corners, dtype=np.int64).reshape(-1, 3) + base)
        self.face_parts.append(np.full(count, part, np.int32))


def _document(data: bytes, kind: str) -> Any:
    """An XCAF document holding the file's shapes (with names and colours for STEP and IGES)."""

    doc = TDocStd_Document(TCollection_ExtendedString("facet"))
    what = {"step": "STEP", "iges": "IGES", "brep": "BREP"}[kind]
    if kind == "brep":
        shape = TopoDS_Shape()
        try:
            BRepTools.Read_s(shape, io.BytesIO(data), BRep_Builder())
        except Exception as exc:
            raise MeshError(f"could not read the BREP data: {type(exc).__name__}") from exc
        if shape.IsNull():
            raise MeshError("could not read the BREP data: it holds no shape")
        XCAFDoc_DocumentTool.ShapeTool_s(doc.Main()).AddShape(shape)
        return doc
    reader = STEPCAFControl_Reader() if kind == "step" else IGESCAFControl_Reader()
    reader.SetColorMode(True)
    reader.SetNameMode(True)
    status = reader.ReadStream("upload", io.BytesIO(data)) if kind == "step" else _read_iges(reader, data)
    if status != IFSelect_ReturnStatus.IFSelect_RetDone:
        raise MeshError(f"could not read the {what} data: OpenCascade's reader says {status.name}")
    if not reader.Transfer(doc):
        raise MeshError(f"the {what} file holds nothing OpenCascade can turn into shapes")
    return doc


def _read_iges(reader: Any, data: bytes) -> Any:
    """OpenCascade reads IGES from a file only: an anonymous in-memory file (memfd), no disk."""
    fd = os.memfd_create("upload.igs")
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        return reader.ReadFile(f"/proc/self/fd/{fd}")
    finally:
        os.close(fd)


def _triangulate(doc: Any) -> None:
    """Mesh every free shape with the deflection rule of this module."""

    labels = Sequence_TDF_Label()
    XCAFDoc_DocumentTool.ShapeTool_s(doc.Main()).GetFreeShapes(labels)
    shapes = [XCAFDoc_ShapeTool.GetShape_s(labels.Value(i)) for i in range(1, labels.Length() + 1)]
    box = Bnd_Box()
    for shape in shapes:
        BRepBndLib.Add_s(shape, box)
    if box.IsVoid():
        raise MeshError("the CAD model has no geometry (an empty bounding box)")
    low, high = box.CornerMin(), box.CornerMax()
    extent = max(high.X() - low.X(), high.Y() - low.Y(), high.Z() - low.Z())
    if not np.isfinite(extent) or extent <= 0.0:
        raise MeshError("the CAD model has zero size")
    for shape in shapes:
        BRepMesh_IncrementalMesh(shape, LINEAR_DEFLECTION * extent, False, ANGULAR_DEFLECTION, True)


def _color(style: Any) -> tuple[float, float, float] | None:
    """The style's surface colour, linear RGB (OpenCascade keeps Quantity_Color linear)."""
    if not style.IsSetColorSurf():
        return None
    rgb = style.GetColorSurf()
    return (round(rgb.Red(), 6), round(rgb.Green(), 6), round(rgb.Blue(), 6))


def _name(label: Any) -> str:

    attribute = TDataStd_Name()
    if label.FindAttribute(TDataStd_Name.GetID_s(), attribute):
        text = attribute.Get().ToExtString()
        return " ".join(str(text).split())[:200] or "part"
    return "part"


def _collect(doc: Any, max_triangles: int) -> _Collected:

    collected = _Collected(max_triangles)
    explorer = XCAFPrs_DocumentExplorer(doc, XCAFPrs_DocumentExplorerFlags_OnlyLeafNodes)
    while explorer.More():
        node = explorer.Current()
        name = _name(node.RefLabel) if _name(node.RefLabel) != "part" else _name(node.Label)
        faces = RWMesh_FaceIterator(node.RefLabel, node.Location, True, node.Style)
        while faces.More():
            if not faces.IsEmptyMesh():
                collected.add_face(faces, collected.part(name, _color(faces.FaceStyle())))
            faces.Next()
        explorer.Next()
    if not collected.count:
        raise MeshError("the CAD model tessellates to no triangles (no faces, or only curves and points)")
    return collected


def tessellate(data: bytes, kind: str, max_triangles: int) -> dict[str, Any]:
    """The file's triangles: ``points`` (V, 3) float64 and ``normals`` (V, 3) float64 (zero rows
    where OpenCascade gave none), ``faces`` (F, 3) int64, ``face_parts`` (F,) int32, ``parts``
    [(name, colour or None)] in the file's units (STEP: millimetres after OpenCascade's unit
    conversion). ``kind``: "step", "iges" or "brep"."""
    doc = _document(data, kind)
    _triangulate(doc)
    collected = _collect(doc, max_triangles)
    return {
        "points": np.asarray(collected.points, dtype=np.float64),
        "normals": np.asarray(collected.normals, dtype=np.float64),
        "faces": np.concatenate(collected.faces),
        "face_parts": np.concatenate(collected.face_parts),
        "parts": list(collected.parts),
    }
