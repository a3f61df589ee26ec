"""VTK (the pip wheel, offscreen EGL render window): vtkSTLReader (points merged) ->
vtkPolyDataNormals (smooth point normals, no splitting) -> Phong-interpolated actor with
Facet's Ka/Kd/Ks/m, one scene light at infinity, SetMultiSamples(4), readback with
GetRGBACharPixelData; thumbnails through vtkWindowToImageFilter + vtkPNGWriter (level 1)."""

from __future__ import annotations

import os

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import _common as common  # noqa: E402
import numpy as np  # noqa: E402
import vtkmodules.vtkRenderingOpenGL2  # noqa: E402,F401  (registers the OpenGL back end)
from vtkmodules.util.numpy_support import vtk_to_numpy  # noqa: E402
from vtkmodules.vtkCommonCore import vtkUnsignedCharArray  # noqa: E402
from vtkmodules.vtkFiltersCore import vtkPolyDataNormals  # noqa: E402
from vtkmodules.vtkIOGeometry import vtkSTLReader  # noqa: E402
from vtkmodules.vtkIOImage import vtkPNGWriter  # noqa: E402
from vtkmodules.vtkRenderingCore import (  # noqa: E402
    vtkActor,
    vtkLight,
    vtkPolyDataMapper,
    vtkRenderer,
    vtkRenderWindow,
    vtkWindowToImageFilter,
)


class Vtk:
    def __init__(self, size: int):
        self.reader = vtkSTLReader()
        self.normals = vtkPolyDataNormals()
        self.normals.SetInputConnection(self.reader.GetOutputPort())
        self.normals.SplittingOff()
        self.normals.ComputePointNormalsOn()
        mapper = vtkPolyDataMapper()
        mapper.SetInputConnection(self.normals.GetOutputPort())
        actor = vtkActor()
        actor.SetMapper(mapper)
        prop = actor.GetProperty()
        prop.SetInterpolationToPhong()
        prop.SetColor(*common.DIFFUSE)
        prop.SetAmbient(common.KA)
        prop.SetDiffuse(common.KD)
        prop.SetSpecular(common.KS)
        prop.SetSpecularPower(common.SHININESS)
        self.ren = vtkRenderer()
        self.ren.AddActor(actor)
        self.ren.SetBackground(0.0, 0.0, 0.0)
        self.ren.AutomaticLightCreationOff()
        self.light = vtkLight()
        self.light.SetLightTypeToSceneLight()
        self.light.SetPositional(False)
        self.ren.AddLight(self.light)
        self.win = vtkRenderWindow()
        self.win.SetOffScreenRendering(1)
        self.win.SetMultiSamples(int(os.environ.get("PEER_VTK_SAMPLES", common.SAMPLES)))  # 0: no MSAA
        self.win.AddRenderer(self.ren)
        self.size = 0
        self.resize(size)
        self.pixels = vtkUnsignedCharArray()
        self.grab = vtkWindowToImageFilter()
        self.grab.SetInput(self.win)
        self.grab.SetInputBufferTypeToRGB()
        self.grab.ReadFrontBufferOff()
        self.writer = vtkPNGWriter()
        self.writer.SetCompressionLevel(1)
        self.writer.SetInputConnection(self.grab.GetOutputPort())

    def resize(self, size: int) -> None:
        if size != self.size:
            self.size = size
            self.win.SetSize(size, size)

    def load(self, path: str) -> None:
        self.reader.SetFileName(path)
        self.normals.Update()
        points = vtk_to_numpy(self.normals.GetOutput().GetPoints().GetData())
        center, radius = common.bounds(points)
        cam = common.framing(center, radius)
        camera = self.ren.GetActiveCamera()
        camera.SetPosition(*cam["eye"])
        camera.SetFocalPoint(*cam["target"])
        camera.SetViewUp(*cam["up"])
        camera.SetViewAngle(cam["fov_y"])
        camera.SetClippingRange(cam["near"], cam["far"])
        self.light.SetFocalPoint(*center)
        self.light.SetPosition(*(center + common.LIGHT_TOWARDS))

    def frame(self) -> np.ndarray:
        self.win.Render()
        self.win.GetRGBACharPixelData(0, 0, self.size - 1, self.size - 1, 0, self.pixels)
        return vtk_to_numpy(self.pixels)

    def save(self, out: str) -> None:
        self.win.Render()
        self.grab.Modified()
        self.writer.SetFileName(out)
        self.writer.Write()


if __name__ == "__main__":
    common.run(Vtk)
