#!/usr/bin/python3
"""VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper) on the same volume, camera, image size
and transfer function as a volstream scene: the peer of bench/render_bench.sh.

Usage: xvfb-run -a /usr/bin/python3 bench/vtk_raycast.py SCENE.json VOLUME.nrrd
           [--origin X Y Z] [--threads 2] [--repeat 5] [--png OUT.png] [--shade]
Prints one CSV line: vtk_ms_median,vtk_ms_min,width,height,threads.
The camera is the scene's (eye, center, up, and fov or ortho_height for an orthographic view) or,
with --camera-from, the one a volstream render drew with (autoFit resolved). Opacity per unit distance in VTK
(ScalarOpacityUnitDistance = the smallest spacing) matches volstream's per level-0 voxel length.
"""
import argparse
import json
import statistics
import sys
import time

import numpy as np
import vtk
from vtk.util import numpy_support

import nrrd_raw  # bench/nrrd_raw.py, next to this script


def read_nrrd(path):
    """A raw-encoded float32 NRRD with an attached header (what `volstream hybon extract` writes)
    as vtkImageData. (VTK's own vtkNrrdReader in Debian 12 is the MPI variant and fails here.)"""
    fields, end, blob = nrrd_raw.read_header(path)
    dims = [int(x) for x in fields["sizes"].split()]
    data = np.frombuffer(blob, dtype="<f4", offset=end, count=dims[0] * dims[1] * dims[2])
    image = vtk.vtkImageData()
    image.SetDimensions(*dims)
    if "spacings" in fields:
        image.SetSpacing(*[float(x) for x in fields["spacings"].split()])
    if "space directions" in fields:  # axis-aligned only: the diagonal is the spacing
        vecs = [[float(c) for c in v.strip("()").split(",")] for v in fields["space directions"].split()]
        image.SetSpacing(*[abs(vecs[i][i]) for i in range(3)])
    if "space origin" in fields:
        image.SetOrigin(*[float(c) for c in fields["space origin"].strip("()").split(",")])
    arr = numpy_support.numpy_to_vtk(np.ascontiguousarray(data), deep=True)
    arr.SetName("scalars")
    image.GetPointData().SetScalars(arr)
    return image


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scene")
    ap.add_argument("volume")
    ap.add_argument("--origin", type=float, nargs=3, default=None)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--png", default=None)
    ap.add_argument("--shade", action="store_true",
                    help="VTK's gradient shading (the peer of a shaded isosurface)")
    ap.add_argument("--camera-from", default=None,
                    help="a `volstream render --stats` JSON: use the camera it drew with")
    a = ap.parse_args()
    scene = json.load(open(a.scene))
    cam = json.load(open(a.camera_from))["camera"] if a.camera_from else scene["camera"]
    width, height = scene["image"]["width"], scene["image"]["height"]

    image = read_nrrd(a.volume)
    if a.origin is not None:
        image.SetOrigin(*a.origin)
    spacing = min(image.GetSpacing())

    color = vtk.vtkColorTransferFunction()
    opacity = vtk.vtkPiecewiseFunction()
    for v, r, g, b, al in scene["transfer_function"]["points"]:
        color.AddRGBPoint(v, r, g, b)
        opacity.AddPoint(v, al)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    prop.SetScalarOpacityUnitDistance(spacing)
    prop.SetInterpolationTypeToLinear()
    if a.shade:
        prop.ShadeOn()
    else:
        prop.ShadeOff()

    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputData(image)
    mapper.SetNumberOfThreads(a.threads)
    mapper.SetSampleDistance(spacing)
    mapper.AutoAdjustSampleDistancesOff()
    mapper.SetImageSampleDistance(1.0)

    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(prop)
    ren = vtk.vtkRenderer()
    bg = scene["image"].get("background", [0, 0, 0, 1])
    ren.SetBackground(bg[0], bg[1], bg[2])
    ren.AddVolume(volume)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetSize(width, height)
    win.AddRenderer(ren)
    c = ren.GetActiveCamera()
    c.SetPosition(*cam["eye"])
    c.SetFocalPoint(*cam["center"])
    c.SetViewUp(*cam["up"])
    if "ortho_height" in cam:  # volstream's orthographic camera: the image spans h vertically
        c.ParallelProjectionOn()
        c.SetParallelScale(cam["ortho_height"] / 2.0)
    else:
        c.SetViewAngle(cam.get("fov", 30))
    ren.ResetCameraClippingRange()

    win.Render()  # first frame: setup, not timed
    times = []
    for i in range(a.repeat):
        # A tiny turn makes every frame a new view (no cached image).
        c.Azimuth(0.01 if i % 2 == 0 else -0.01)
        ren.ResetCameraClippingRange()
        t0 = time.perf_counter()
        win.Render()
        times.append((time.perf_counter() - t0) * 1000.0)
    if a.png:
        w2i = vtk.vtkWindowToImageFilter()
        w2i.SetInput(win)
        w2i.Update()
        wr = vtk.vtkPNGWriter()
        wr.SetFileName(a.png)
        wr.SetInputConnection(w2i.GetOutputPort())
        wr.Write()
    print("%.2f,%.2f,%d,%d,%d" % (statistics.median(times), min(times), width, height, a.threads))


if __name__ == "__main__":
    sys.exit(main())
