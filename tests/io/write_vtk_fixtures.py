#!/usr/bin/python3
"""Writes MetaImage and legacy VTK fixtures with VTK's own writers (an independent implementation)
for the reader tests: random shapes and sample types, raw and compressed, binary and ASCII, and
a manifest naming each file with its truth (the numpy array written, little-endian, x fastest).

Usage: write_vtk_fixtures.py OUT_DIR SEED [SLC_FILE]
With SLC_FILE, VTK's vtkSLCReader also decodes that file into slc_truth.bin for a cross-check.
Exit status 3 when vtk or numpy cannot be imported (the tests then skip)."""
import os
import sys

try:
    import numpy as np
    import vtk
    from vtk.util import numpy_support as ns
except Exception as e:  # noqa: BLE001 - any import failure means "no writer here"
    print("vtk/numpy not importable: %s" % e, file=sys.stderr)
    sys.exit(3)

out, seed = sys.argv[1], int(sys.argv[2])
rng = np.random.default_rng(seed)
manifest = []

TYPES = ["uint8", "int8", "uint16", "int16", "uint32", "int32", "int64", "uint64",
         "float32", "float64"]


def random_array(shape_zyx, dtype):
    dt = np.dtype(dtype)
    if dt.kind == "f":
        return (rng.standard_normal(shape_zyx) * 1000).astype(dt)
    info = np.iinfo(dt)
    return rng.integers(info.min, info.max, size=shape_zyx, dtype=dt, endpoint=True)


def image(a, spacing, origin, name="values"):
    img = vtk.vtkImageData()
    nz, ny, nx = a.shape
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*spacing)
    img.SetOrigin(*origin)
    arr = ns.numpy_to_vtk(a.ravel(), deep=1, array_type=ns.get_vtk_array_type(a.dtype))
    arr.SetName(name)
    img.GetPointData().SetScalars(arr)
    return img


def record(name, a, spacing, origin, array=""):
    truth = name + (("." + array) if array else "") + ".truth"
    a.astype(a.dtype.newbyteorder("<")).tofile(os.path.join(out, truth))
    nz, ny, nx = a.shape
    manifest.append(" ".join([name, truth, str(nx), str(ny), str(nz), a.dtype.name] +
                             ["%.17g" % v for v in spacing] + ["%.17g" % v for v in origin] +
                             [array or "-"]))


for i in range(14):
    dtype = TYPES[i % len(TYPES)]
    shape = tuple(int(v) for v in rng.integers(1, 12, size=3))  # z, y, x
    if i % 5 == 0:
        shape = (int(rng.integers(2, 9)), int(rng.integers(20, 40)), int(rng.integers(20, 40)))
    a = random_array(shape, dtype)
    spacing = tuple(float(v) for v in rng.uniform(0.1, 4.0, size=3))
    origin = tuple(float(v) for v in rng.uniform(-50, 50, size=3))
    img = image(a, spacing, origin)

    # MetaImage: .mha (LOCAL) compressed or not, .mhd + .raw (vtkMetaImageWriter has no
    # 64-bit integer types).
    compressed = i % 2 == 0
    if a.dtype.itemsize == 8 and a.dtype.kind != "f":
        img = None
    for ext, comp in (("mha", compressed), ("mhd", not compressed)):
        if img is None:
            break
        w = vtk.vtkMetaImageWriter()
        w.SetFileName(os.path.join(out, "f%02d.%s" % (i, ext)))
        if ext == "mhd":
            w.SetRAWFileName(os.path.join(out, "f%02d_data.%s" % (i, "zraw" if comp else "raw")))
        w.SetCompression(comp)
        w.SetInputData(img)
        w.Write()
        record("f%02d.%s" % (i, ext), a, spacing, origin)

    # Legacy VTK STRUCTURED_POINTS, binary and ASCII. ASCII floats round-trip only through
    # VTK's own precision, so ASCII fixtures use integer-valued samples.
    for binary in (True, False):
        b = a if binary or a.dtype.kind != "f" else np.round(a).astype(a.dtype)
        name = "f%02d_%s.vtk" % (i, "bin" if binary else "asc")
        w = vtk.vtkStructuredPointsWriter() if i % 3 else vtk.vtkDataSetWriter()
        w.SetFileName(os.path.join(out, name))
        w.SetInputData(image(b, spacing, origin, "scalars%d" % i))
        if binary:
            w.SetFileTypeToBinary()
        else:
            w.SetFileTypeToASCII()
        w.Write()
        record(name, b, spacing, origin)

# Several point arrays: one SCALARS attribute plus FIELD arrays, chosen by name.
# Integer-valued floats: VTK's ASCII writer prints 6 significant digits.
a = np.round(random_array((3, 5, 7), "float32") / 10).astype(np.float32)
b = random_array((3, 5, 7), "int16")
img = image(a, (1, 1, 1), (0, 0, 0), "density")
extra = ns.numpy_to_vtk(b.ravel(), deep=1, array_type=ns.get_vtk_array_type(b.dtype))
extra.SetName("label")
img.GetPointData().AddArray(extra)
for binary in (True, False):
    name = "multi_%s.vtk" % ("bin" if binary else "asc")
    w = vtk.vtkStructuredPointsWriter()
    w.SetFileName(os.path.join(out, name))
    w.SetInputData(img)
    if binary:
        w.SetFileTypeToBinary()
    else:
        w.SetFileTypeToASCII()
    w.Write()
    record(name, a, (1, 1, 1), (0, 0, 0), "density")
    record(name, b, (1, 1, 1), (0, 0, 0), "label")

if len(sys.argv) > 3:
    r = vtk.vtkSLCReader()
    r.SetFileName(sys.argv[3])
    r.Update()
    d = r.GetOutput()
    ns.vtk_to_numpy(d.GetPointData().GetScalars()).astype(np.uint8).tofile(
        os.path.join(out, "slc_truth.bin"))
    with open(os.path.join(out, "slc_truth.txt"), "w") as f:
        f.write("%d %d %d\n" % d.GetDimensions())

with open(os.path.join(out, "manifest.txt"), "w") as f:
    f.write("\n".join(manifest) + "\n")
