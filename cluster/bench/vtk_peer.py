"""VTK as the render suite's peer: its two volume mappers on one brick's texels.

::

    vtk_session(brick, meta, style, views, size, threads)
        -> (info, {"gpu": VtkMapper, "fixed": VtkMapper})   # {} without vtk
    VtkMapper.render(view) -> wall seconds of one frame

The mappers get the same texels, image size, colour and opacity transfer
function (per index, from our palettes) and shading on as our renderers:
vtkGPUVolumeRayCastMapper (EGL, offscreen) and
vtkFixedPointVolumeRayCastMapper. ``vtk`` is the optional ``peer`` extra;
without it the session reports why and renders nothing.
"""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from cluster.style import Camera, build_palettes


class VtkMapper:
    """One VTK volume mapper on the brick's texels, rendering our views one at a time."""

    def __init__(self, vtk: Any, img: Any, cls: Any, pal: Any, meta: Any, size: int) -> None:
        self.mapper = mapper = cls()
        mapper.SetInputData(img)
        mapper.SetAutoAdjustSampleDistances(0)
        mapper.SetSampleDistance(float(pal.ds))
        prop = vtk.vtkVolumeProperty()
        ctf, otf = vtk.vtkColorTransferFunction(), vtk.vtkPiecewiseFunction()
        for i in range(256):  # the same TF, per index
            r, g, b, a = (float(v) for v in pal.tf[0, i])
            ctf.AddRGBPoint(i, r, g, b)
            otf.AddPoint(i, a)
        prop.SetColor(ctf)
        prop.SetScalarOpacity(otf)
        prop.SetScalarOpacityUnitDistance(float(meta.dref))
        prop.SetInterpolationTypeToLinear()
        prop.ShadeOn()
        prop.SetSpecular(0.4)
        prop.SetSpecularPower(24)
        volume = vtk.vtkVolume()
        volume.SetMapper(mapper)
        volume.SetProperty(prop)
        self.ren = ren = vtk.vtkRenderer()
        ren.AddVolume(volume)
        ren.SetBackground(1, 1, 1)
        self.win = win = vtk.vtkRenderWindow()
        win.SetOffScreenRendering(1)
        win.AddRenderer(ren)
        win.SetSize(size, size)
        ren.GetActiveCamera().ParallelProjectionOn()

    def render(self, v: Any) -> float:
        """Wall seconds of one frame of view ``v``."""
        cam = self.ren.GetActiveCamera()
        cam.SetPosition(*v.eye)
        cam.SetFocalPoint(*v.center)
        cam.SetViewUp(*v.up)
        cam.SetParallelScale(v.ortho_height / 2)
        self.ren.ResetCameraClippingRange()
        t = time.perf_counter()
        self.win.Render()
        return time.perf_counter() - t

    def close(self) -> str:
        name = type(self.win).__name__
        self.win.Finalize()
        return name


def vtk_session(
    brick: Any, meta: Any, style: Any, views: list[Any], size: int, threads: int | None = None
) -> tuple[dict[str, Any], dict[str, VtkMapper]]:
    """VTK's two mappers on the same texels (``{}`` and the reason when VTK is missing);
    the fixed-point one gets ``threads`` threads (those of our CPU backend) when given.
    Each has rendered one frame (the first uploads the volume)."""
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        import vtk
        from vtk.util import numpy_support
    except ImportError as exc:
        return {"available": False, "reason": str(exc)}, {}
    if threads:
        vtk.vtkMultiThreader.SetGlobalMaximumNumberOfThreads(int(threads))
    pal = build_palettes(style, views[0], meta, Camera.from_view(views[0]))
    img = vtk.vtkImageData()
    nz, ny, nx = brick.scalar.shape
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*map(float, brick.step_xyz))
    img.SetOrigin(*map(float, brick.origin_xyz))
    arr = numpy_support.numpy_to_vtk(
        np.ascontiguousarray(brick.scalar).ravel(), deep=True, array_type=vtk.VTK_UNSIGNED_CHAR
    )
    img.GetPointData().SetScalars(arr)
    info: dict[str, Any] = {
        "available": True,
        "version": vtk.vtkVersion.GetVTKVersion(),
        "threads": vtk.vtkMultiThreader.GetGlobalMaximumNumberOfThreads() or "(all cores)",
    }
    mappers = {
        "gpu": VtkMapper(vtk, img, vtk.vtkGPUVolumeRayCastMapper, pal, meta, size),
        "fixed": VtkMapper(vtk, img, vtk.vtkFixedPointVolumeRayCastMapper, pal, meta, size),
    }
    for m in mappers.values():
        m.render(views[0])
    return info, mappers
