#!/usr/bin/python3
"""Writes Zarr v2 fixtures with zarr-python and numcodecs (an independent implementation) for the
reader tests: random shapes, dtypes (both byte orders), chunkings, compressors and dimension
separators, some chunks deleted (read back as fill_value), a 4D array, a group of two arrays and
an OME-Zarr (NGFF 0.4) multiscale group; a manifest names each store with its truth (what
zarr-python reads, little-endian, x fastest).

Usage: write_zarr_fixtures.py OUT_DIR SEED
Manifest lines: STORE ARRAY TRUTH X Y Z STEPS TYPE SX SY SZ OX OY OZ (ARRAY "-" for none).
Exit status 3 when zarr, numcodecs or numpy cannot be imported (the tests then skip)."""
import os
import shutil
import sys

try:
    import numpy as np
    import numcodecs
    import zarr
except Exception as e:  # noqa: BLE001 - any import failure means "no writer here"
    print("zarr/numcodecs/numpy not importable: %s" % e, file=sys.stderr)
    sys.exit(3)

out, seed = sys.argv[1], int(sys.argv[2])
rng = np.random.default_rng(seed)
manifest = []

TYPES = ["u1", "i1", "u2", "i2", "u4", "i4", "u8", "i8", "f4", "f8"]
NAMES = {"u1": "uint8", "i1": "int8", "u2": "uint16", "i2": "int16", "u4": "uint32",
         "i4": "int32", "u8": "uint64", "i8": "int64", "f4": "float32", "f8": "float64"}


def compressors():
    return [None,
            numcodecs.Blosc(cname="lz4", clevel=5, shuffle=numcodecs.Blosc.SHUFFLE),
            numcodecs.Blosc(cname="zstd", clevel=3, shuffle=numcodecs.Blosc.BITSHUFFLE),
            numcodecs.Blosc(cname="zlib", clevel=2, shuffle=numcodecs.Blosc.NOSHUFFLE),
            numcodecs.Zlib(level=3), numcodecs.GZip(level=4), numcodecs.Zstd(level=2),
            numcodecs.LZ4(acceleration=1)]


def random_data(shape, code):
    dt = np.dtype("<" + code)
    if dt.kind == "f":
        return rng.normal(10.0, 50.0, size=shape).astype(dt)
    info = np.iinfo(dt)
    lo, hi = max(info.min, -(1 << 40)), min(info.max, 1 << 40)
    return rng.integers(lo, hi, size=shape, endpoint=True, dtype=dt)


def chunk_files(path):
    files = []
    for root, _, names in os.walk(path):
        for n in names:
            if not n.startswith("."):
                files.append(os.path.join(root, n))
    return sorted(files)


def record(store, array, truth_name, truth, code, steps=1, spacing=(1, 1, 1), origin=(0, 0, 0),
           time_axis=None):
    z, y, x = truth.shape[-3:]
    truth.astype("<" + code).tofile(os.path.join(out, truth_name))
    manifest.append(" ".join(str(v) for v in [store, array or "-", truth_name, x, y, z, steps,
                                              NAMES[code], *spacing, *origin, time_axis or "-"]))


# Random single arrays: every compressor and dtype, both separators, some chunks deleted.
comps = compressors()
for i in range(14):
    code = TYPES[i % len(TYPES)]
    order = "<" if rng.random() < 0.6 else ">"
    if code in ("u1", "i1"):
        order = "|"
    shape = tuple(int(v) for v in rng.integers(1, 19, size=3))
    chunks = tuple(int(rng.integers(1, s + 4)) for s in shape)
    comp = comps[i % len(comps)]
    sep = "/" if i % 2 else "."
    fill = 0 if i % 3 == 0 else (float("nan") if code[0] == "f" and i % 3 == 1 else 7)
    name = "a%02d.zarr" % i
    path = os.path.join(out, name)
    arr = zarr.open_array(path, mode="w", shape=shape, chunks=chunks, dtype=order + code,
                          compressor=comp, fill_value=fill, dimension_separator=sep)
    arr[...] = random_data(shape, code)
    files = chunk_files(path)
    for f in files:
        if len(files) > 1 and rng.random() < 0.3:
            os.remove(f)
    truth = zarr.open_array(path, mode="r")[...]
    record(name, None, name + ".truth", truth, code)

# float16, both byte orders, with NaN, infinities and subnormals: read as float32 (exact).
for k, order in enumerate("<>"):
    name = "half%d.zarr" % k
    path = os.path.join(out, name)
    shape = tuple(int(v) for v in rng.integers(2, 12, size=3))
    data = rng.normal(0.0, 2000.0, size=shape).astype("<f2")
    flat = data.reshape(-1)
    flat[:4] = [np.nan, np.inf, -np.inf, np.float16(3e-7)]
    arr = zarr.open_array(path, mode="w", shape=shape, chunks=tuple(max(1, s // 2) for s in shape),
                          dtype=order + "f2", compressor=comps[k], fill_value=float("nan"))
    arr[...] = data
    truth = zarr.open_array(path, mode="r")[...].astype("<f4")
    record(name, None, name + ".truth", truth, "f4")

def series(name, shape, chunks, dtype, compressor, axis, time_axis=None, dims=None, **kw):
    """A 4D array with time on `axis`, recorded once per step."""
    arr = zarr.open_array(os.path.join(out, name), mode="w", shape=shape, chunks=chunks,
                          dtype=dtype, compressor=compressor, **kw)
    data = random_data(shape, dtype[1:])
    arr[...] = data
    if dims:
        arr.attrs["_ARRAY_DIMENSIONS"] = dims
    stem = name.split(".")[0]
    for t in range(shape[axis]):
        record(name, None, "%s_%d.truth" % (stem, t), np.take(data, t, axis=axis), dtype[1:],
               steps=shape[axis], time_axis=time_axis)


# 4D, time first: each step is a volume.
series("t4.zarr", (3, 5, 6, 7), (2, 3, 4, 5), "<f4", numcodecs.Blosc(cname="lz4"), 0,
       dimension_separator="/")
# Time in the middle, named by xarray's _ARRAY_DIMENSIONS, and time last (x strided in a chunk),
# by index: --time-axis picks them.
series("tmid.zarr", (5, 3, 6, 7), (2, 2, 4, 5), "<i2", numcodecs.Zstd(), 1, time_axis="time",
       dims=["depth", "time", "lat", "lon"], fill_value=0)
series("tlast.zarr", (4, 5, 6, 3), (3, 2, 4, 2), ">f8", numcodecs.Blosc(cname="zstd"), 3,
       time_axis="3", dimension_separator="/")

# A group with two 3D arrays (and a 2D one, no candidate).
path = os.path.join(out, "group.zarr")
g = zarr.open_group(path, mode="w")
va = random_data((4, 5, 6), "i2")
vb = random_data((6, 5, 4), "f8")
g.create_dataset("alpha", data=va, chunks=(2, 2, 2), compressor=numcodecs.Zstd())
sub = g.create_group("nested")
sub.create_dataset("beta", data=vb, chunks=(3, 5, 4), compressor=None)
g.create_dataset("flat", data=np.zeros((4, 4), "u1"))
record("group.zarr", "alpha", "alpha.truth", va, "i2")
record("group.zarr", "nested/beta", "beta.truth", vb, "f8")

# OME-Zarr 0.4: two levels, (t, c, z, y, x) with t = c = 1, scale and translation per dataset.
path = os.path.join(out, "ome.zarr")
g = zarr.open_group(path, mode="w")
v0 = random_data((1, 1, 6, 8, 10), "u2")
g.create_dataset("0", data=v0, chunks=(1, 1, 4, 4, 4), compressor=numcodecs.Blosc(),
                 dimension_separator="/")
g.create_dataset("1", data=v0[:, :, ::2, ::2, ::2], chunks=(1, 1, 4, 4, 4),
                 dimension_separator="/")
axes = [{"name": "t", "type": "time"}, {"name": "c", "type": "channel"},
        {"name": "z", "type": "space", "unit": "micrometer"},
        {"name": "y", "type": "space", "unit": "micrometer"},
        {"name": "x", "type": "space", "unit": "micrometer"}]
g.attrs["multiscales"] = [{
    "version": "0.4", "name": "fixture", "axes": axes,
    "datasets": [
        {"path": "0", "coordinateTransformations": [
            {"type": "scale", "scale": [1.0, 1.0, 0.5, 0.25, 0.125]},
            {"type": "translation", "translation": [0.0, 0.0, 3.0, 2.0, 1.0]}]},
        {"path": "1", "coordinateTransformations": [
            {"type": "scale", "scale": [1.0, 1.0, 1.0, 0.5, 0.25]}]}],
}]
record("ome.zarr", None, "ome.truth", v0[0, 0], "u2", spacing=(0.125, 0.25, 0.5),
       origin=(1.0, 2.0, 3.0))

with open(os.path.join(out, "manifest.txt"), "w") as f:
    f.write("\n".join(manifest) + "\n")
