"""Writes the small CAD files of tests/mesh/test_cad.py with OpenCascade (``facet[cad]``):

- ``bench.step``: an assembly "bench" of a block (a 20 x 20 x 10 box, red, its top face blue: a
  face's own colour), a peg (a cylinder whose *instance* is green, the shape has no colour) and a
  tray sub-assembly (its instance yellow) holding a plate without a colour of its own (inherits it);
- ``bench_x1000.step``: the same, every length x 1000 (the deflection follows the size);
- ``bench.igs``: the same assembly as IGES (colours per entity); ``bench.brep``: the shapes alone.

Run: ``.venv/bin/python tests/mesh/data/make_cad.py`` (rewrites the files beside it), or
``make_cad.py --assembly OUT.step N``: an assembly of N distinct coloured parts (boxes, cylinders,
spheres, cones, tori of random sizes on a grid; seed 1) for docs/performance.md (N = 2600: ~20 MB).
"""

from __future__ import annotations

import math
import random
import sys
from pathlib import Path

from OCP.BRep import BRep_Builder
from OCP.BRepGProp import BRepGProp
from OCP.BRepPrimAPI import (
    BRepPrimAPI_MakeBox,
    BRepPrimAPI_MakeCone,
    BRepPrimAPI_MakeCylinder,
    BRepPrimAPI_MakeSphere,
    BRepPrimAPI_MakeTorus,
)
from OCP.BRepTools import BRepTools
from OCP.gp import gp_Pnt, gp_Trsf, gp_Vec
from OCP.GProp import GProp_GProps
from OCP.IFSelect import IFSelect_ReturnStatus
from OCP.IGESCAFControl import IGESCAFControl_Writer
from OCP.Interface import Interface_Static
from OCP.Quantity import Quantity_Color, Quantity_TOC_sRGB
from OCP.STEPCAFControl import STEPCAFControl_Writer
from OCP.STEPControl import STEPControl_AsIs
from OCP.TCollection import TCollection_ExtendedString
from OCP.TDataStd import TDataStd_Name
from OCP.TDocStd import TDocStd_Document
from OCP.TopAbs import TopAbs_FACE
from OCP.TopExp import TopExp_Explorer
from OCP.TopLoc import TopLoc_Location
from OCP.TopoDS import TopoDS, TopoDS_Compound
from OCP.XCAFDoc import XCAFDoc_ColorSurf, XCAFDoc_DocumentTool

HERE = Path(__file__).resolve().parent
# sRGB 8-bit colours as the files store them (OpenCascade decodes them to linear on reading)
RED, BLUE, GREEN, YELLOW = (200, 30, 30), (40, 60, 220), (30, 180, 60), (230, 200, 40)


def _color(rgb: tuple[int, int, int]) -> Quantity_Color:
    return Quantity_Color(rgb[0] / 255, rgb[1] / 255, rgb[2] / 255, Quantity_TOC_sRGB)


def _top_face(shape, height: float):
    explorer = TopExp_Explorer(shape, TopAbs_FACE)
    while explorer.More():
        face = TopoDS.Face(explorer.Current())
        props = GProp_GProps()
        BRepGProp.SurfaceProperties_s(face, props)
        if abs(props.CentreOfMass().Z() - height) < 1e-9 * max(1.0, height):
            return face
        explorer.Next()
    raise AssertionError("no top face")


def _moved(x: float, y: float, z: float) -> TopLoc_Location:
    trsf = gp_Trsf()
    trsf.SetTranslation(gp_Vec(x, y, z))
    return TopLoc_Location(trsf)


def bench(scale: float) -> tuple[TDocStd_Document, list]:
    doc = TDocStd_Document(TCollection_ExtendedString("XmlOcaf"))
    shapes = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    colors = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
    block = BRepPrimAPI_MakeBox(gp_Pnt(0, 0, 0), 20 * scale, 20 * scale, 10 * scale).Shape()
    peg = BRepPrimAPI_MakeCylinder(4 * scale, 10 * scale).Shape()
    plate = BRepPrimAPI_MakeBox(gp_Pnt(0, 0, 0), 20 * scale, 12 * scale, 2 * scale).Shape()
    root = shapes.NewShape()
    tray = shapes.NewShape()
    labels = {}
    for name, shape in (("block", block), ("peg", peg), ("plate", plate)):
        labels[name] = shapes.AddShape(shape, False)
        TDataStd_Name.Set_s(labels[name], TCollection_ExtendedString(name))
    for label, name in ((root, "bench"), (tray, "tray")):
        TDataStd_Name.Set_s(label, TCollection_ExtendedString(name))
    colors.SetColor(labels["block"], _color(RED), XCAFDoc_ColorSurf)
    top = shapes.AddSubShape(labels["block"], _top_face(block, 10 * scale))
    colors.SetColor(top, _color(BLUE), XCAFDoc_ColorSurf)
    shapes.AddComponent(root, labels["block"], _moved(0, 0, 0))
    peg_instance = shapes.AddComponent(root, labels["peg"], _moved(34 * scale, 10 * scale, 0))
    colors.SetColor(peg_instance, _color(GREEN), XCAFDoc_ColorSurf)
    shapes.AddComponent(tray, labels["plate"], TopLoc_Location())
    tray_instance = shapes.AddComponent(root, tray, _moved(0, -20 * scale, 0))
    colors.SetColor(tray_instance, _color(YELLOW), XCAFDoc_ColorSurf)
    shapes.UpdateAssemblies()
    return doc, [block, peg.Moved(_moved(34 * scale, 10 * scale, 0)), plate.Moved(_moved(0, -20 * scale, 0))]


def _primitive(kind: int, a: float, b: float, c: float):
    """A box, cylinder, sphere, cone or torus (``kind`` 0-4) of sizes a, b, c."""
    if kind == 0:
        return BRepPrimAPI_MakeBox(a, b, c).Shape()
    if kind == 1:
        return BRepPrimAPI_MakeCylinder(a / 2, c).Shape()
    if kind == 2:
        return BRepPrimAPI_MakeSphere(a / 2).Shape()
    if kind == 3:
        return BRepPrimAPI_MakeCone(a / 2, b / 4, c).Shape()
    return BRepPrimAPI_MakeTorus(a / 2, b / 6).Shape()


def assembly(path: Path, count: int) -> None:
    """``count`` distinct shapes (none instanced twice, so the file grows with them), each its own
    coloured part of one assembly."""
    rng = random.Random(1)
    doc = TDocStd_Document(TCollection_ExtendedString("XmlOcaf"))
    shapes = XCAFDoc_DocumentTool.ShapeTool_s(doc.Main())
    colors = XCAFDoc_DocumentTool.ColorTool_s(doc.Main())
    root = shapes.NewShape()
    TDataStd_Name.Set_s(root, TCollection_ExtendedString("assembly"))
    side = math.ceil(count ** (1 / 3))
    for i in range(count):
        a, b, c = (rng.uniform(2, 8) for _ in range(3))
        shape = _primitive(i % 5, a, b, c)
        label = shapes.AddShape(shape, False)
        TDataStd_Name.Set_s(label, TCollection_ExtendedString(f"part {i}"))
        colors.SetColor(label, _color((rng.randrange(256), rng.randrange(256), rng.randrange(256))),
                        XCAFDoc_ColorSurf)
        x, y, z = i % side, (i // side) % side, i // (side * side)
        shapes.AddComponent(root, label, _moved(10.0 * x, 10.0 * y, 10.0 * z))
    shapes.UpdateAssemblies()
    writer = STEPCAFControl_Writer()
    writer.Transfer(doc, STEPControl_AsIs)
    assert writer.Write(str(path)) == IFSelect_ReturnStatus.IFSelect_RetDone


def main() -> int:
    if sys.argv[1:2] == ["--assembly"]:
        assembly(Path(sys.argv[2]), int(sys.argv[3]))
        print(sys.argv[2], Path(sys.argv[2]).stat().st_size)
        return 0
    Interface_Static.SetCVal_s("write.step.schema", "AP214IS")
    for scale, stem in ((1.0, "bench"), (1000.0, "bench_x1000")):
        doc, solids = bench(scale)
        writer = STEPCAFControl_Writer()
        writer.SetColorMode(True)
        writer.SetNameMode(True)
        writer.Transfer(doc, STEPControl_AsIs)
        assert writer.Write(str(HERE / f"{stem}.step")) == IFSelect_ReturnStatus.IFSelect_RetDone
        if scale == 1.0:
            iges = IGESCAFControl_Writer()
            iges.SetColorMode(True)
            iges.SetNameMode(True)
            iges.Transfer(doc)
            assert iges.Write(str(HERE / "bench.igs"))
            compound = TopoDS_Compound()
            builder = BRep_Builder()
            builder.MakeCompound(compound)
            for solid in solids:
                builder.Add(compound, solid)
            BRepTools.Write_s(compound, str(HERE / "bench.brep"))
    for path in sorted(HERE.glob("bench*")):
        print(path.name, path.stat().st_size)
    return 0


if __name__ == "__main__":
    sys.exit(main())
