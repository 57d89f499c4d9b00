#!/usr/bin/env python3
"""HDF5 and NetCDF test fixtures written by the libraries' own Python bindings (h5py, netCDF4).

usage: write_array_fixtures.py OUT_DIR SEED

Writes random shapes, sample types, chunkings and filters, and for every volume the values the
library itself reads back (all time steps, little-endian, (t, z, y, x) C order) as NAME.bin, with
one manifest line each:
  FILE ARRAY TIME_AXIS X Y Z STEPS TYPE TRUTH SX SY SZ OX OY OZ FLIPX FLIPY FLIPZ NAN
(ARRAY/TIME_AXIS '-' when not needed to open it). Files for the error tests are written beside.
Exits 3 when h5py, netCDF4 or numpy cannot be imported.
"""
import os
import sys

try:
    import numpy as np
    import h5py
    import netCDF4
except ImportError as e:  # the C++ test skips visibly
    print("missing:", e, file=sys.stderr)
    sys.exit(3)

out, seed = sys.argv[1], int(sys.argv[2])
rng = np.random.default_rng(seed)
manifest = []

NAMES = {"u1": "uint8", "i1": "int8", "u2": "uint16", "i2": "int16", "u4": "uint32",
         "i4": "int32", "u8": "uint64", "i8": "int64", "f4": "float32", "f8": "float64"}


def random_values(dtype, shape):
    dt = np.dtype(dtype)
    if dt.kind == "f":
        return rng.uniform(-1000, 1000, size=shape).astype(dt)
    info = np.iinfo(dt)
    return rng.integers(info.min, info.max, size=shape, endpoint=True, dtype=dt)


def record(fname, array, time_axis, truth, spacing=(1, 1, 1), origin=(0, 0, 0),
           flips=(0, 0, 0), engine_type=None):
    """truth: numpy array (t, z, y, x) or (z, y, x) of what the library reads."""
    t = truth if truth.ndim == 4 else truth[np.newaxis]
    steps, z, y, x = t.shape
    kind = engine_type or NAMES[t.dtype.str[1:]]
    le = t.astype(t.dtype.newbyteorder("<"))
    name = fname.replace("/", "_") + "." + (array or "only").strip("/").replace("/", "_") + ".bin"
    le.tofile(os.path.join(out, name))
    nan = int(t.dtype.kind == "f" and bool(np.isnan(t).any()))
    manifest.append(" ".join(str(v) for v in [
        fname, array or "-", time_axis or "-", x, y, z, steps, kind, name, *spacing, *origin,
        *flips, nan]))


# --- HDF5 ---------------------------------------------------------------------------------------
H5_TYPES = ["u1", "i1", "u2", "i2", "u4", "i4", "u8", "i8", "f4", "f8", ">i2", ">f8", ">u4", "f2"]
FILTERS = ["none", "gzip", "shuffle+gzip", "fletcher32", "scaleoffset", "gzip+fletcher32"]
for i in range(18):
    dtype = H5_TYPES[i % len(H5_TYPES)]
    filt = FILTERS[i % len(FILTERS)]
    four_d = i % 5 == 4
    shape = tuple(int(v) for v in rng.integers(1, 13, size=3))
    if four_d:
        shape = (int(rng.integers(2, 4)),) + shape
    data = random_values(np.dtype(dtype).newbyteorder("=") if dtype != "f2" else "f4", shape)
    if dtype == "f2":
        data = data.astype("f2")
    fname = "h5_%02d.h5" % i
    kw = {}
    if filt != "none" or i % 3 == 0:
        kw["chunks"] = tuple(int(rng.integers(1, s + 1)) for s in shape)
    if "gzip" in filt:
        kw["compression"] = "gzip"
        kw["compression_opts"] = int(rng.integers(1, 10))
    if "shuffle" in filt:
        kw["shuffle"] = True
    if "fletcher32" in filt:
        kw["fletcher32"] = True
    if filt == "scaleoffset":
        kw["scaleoffset"] = 0 if np.dtype(dtype).kind in "ui" else 3
    path = "/grp/sub/data" if i % 4 == 1 else "/volume"
    with h5py.File(os.path.join(out, fname), "w") as f:
        f.create_dataset("note_1d", data=np.arange(7, dtype="f4"))  # not a 3D candidate
        ds = f.create_dataset(path, data=data, dtype=np.dtype(dtype), **kw)
    with h5py.File(os.path.join(out, fname), "r") as f:
        back = f[path][...]
    # float16 widens to float32 in the reader (HDF5 converts).
    if back.dtype == np.float16:
        back = back.astype("f4")
    record(fname, path if i % 2 else None, None, back)

# Chunks never written read as the fill value; big-endian samples through shuffle and gzip.
with h5py.File(os.path.join(out, "h5_sparse.h5"), "w") as f:
    ds = f.create_dataset("data", shape=(9, 10, 11), dtype="<i4", chunks=(4, 3, 5),
                          compression="gzip", fillvalue=-7)
    ds[1:3, 2:8, :] = random_values("i4", (2, 6, 11))
    f.create_dataset("be", data=random_values("f8", (7, 9, 13)).astype(">f8"), chunks=(3, 4, 5),
                     shuffle=True, compression="gzip")
with h5py.File(os.path.join(out, "h5_sparse.h5"), "r") as f:
    record("h5_sparse.h5", "data", None, f["data"][...])
    record("h5_sparse.h5", "be", None, f["be"][...])

# Time on axis 1, named by h5py's dimension labels.
with h5py.File(os.path.join(out, "h5_labels.h5"), "w") as f:
    d = random_values("i2", (4, 3, 5, 6))  # (z, time, y, x)
    ds = f.create_dataset("data", data=d, chunks=(2, 1, 5, 3), compression="gzip")
    for k, label in enumerate(["z", "time", "y", "x"]):
        ds.dims[k].label = label
record("h5_labels.h5", None, "time", np.transpose(d, (1, 0, 2, 3)))

# Dimension scales (HDF5's coordinate variables): time on axis 1 found by its scale's name, z
# uniform ascending, y uniform descending (a flip), x not uniform (ignored).
with h5py.File(os.path.join(out, "h5_scales.h5"), "w") as f:
    d = random_values("f4", (4, 3, 5, 6))  # (z, time, y, x)
    ds = f.create_dataset("data", data=d, chunks=(2, 1, 5, 3), compression="gzip")
    scales = {"t": np.arange(3.0), "depth": 10 + 0.5 * np.arange(4),
              "northing": (7 - 2 * np.arange(5)).astype("f4"),
              "easting": np.cumsum(np.arange(1, 7) ** 2).astype("f8")}
    for k, (name, values) in enumerate(zip(["depth", "t", "northing", "easting"],
                                           [scales["depth"], scales["t"], scales["northing"],
                                            scales["easting"]])):
        f.create_dataset(name, data=values)
        f[name].make_scale("time" if name == "t" else name)
        ds.dims[k].attach_scale(f[name])
record("h5_scales.h5", "data", "time", np.transpose(d, (1, 0, 2, 3)), spacing=(1, 2, 0.5),
       origin=(0, 7, 10), flips=(0, 1, 0))

# Several candidates: --array chooses, none given is an error listing them.
with h5py.File(os.path.join(out, "h5_multi.h5"), "w") as f:
    a = random_values("f4", (3, 4, 5))
    b = random_values("u2", (2, 6, 7))
    f.create_dataset("alpha", data=a)
    f.create_dataset("group/beta", data=b, chunks=(1, 3, 7), compression="gzip")
    f.create_dataset("plane", data=random_values("f4", (4, 5)))
record("h5_multi.h5", "alpha", None, a)
record("h5_multi.h5", "/group/beta", None, b)

# Error fixtures: lzf (h5py's own filter), a compound dataset, huge dims, a truncated copy.
with h5py.File(os.path.join(out, "h5_lzf.h5"), "w") as f:
    f.create_dataset("data", data=random_values("f4", (4, 5, 6)), compression="lzf")
with h5py.File(os.path.join(out, "h5_compound.h5"), "w") as f:
    f.create_dataset("data", data=np.zeros((2, 3, 4), dtype=[("a", "f4"), ("b", "i2")]))
with h5py.File(os.path.join(out, "h5_huge.h5"), "w") as f:
    f.create_dataset("data", shape=(1 << 20, 1 << 20, 1 << 20), dtype="f4", chunks=(64, 64, 64))
with h5py.File(os.path.join(out, "h5_big_for_truncation.h5"), "w") as f:
    f.create_dataset("data", data=random_values("f4", (16, 32, 32)))
with h5py.File(os.path.join(out, "h5_corrupt_chunk.h5"), "w") as f:
    f.create_dataset("data", data=random_values("f4", (16, 32, 32)), chunks=(4, 8, 8),
                     compression="gzip")
blob = bytearray(open(os.path.join(out, "h5_corrupt_chunk.h5"), "rb").read())
blob[len(blob) * 3 // 5:len(blob) * 3 // 5 + 64] = bytes(range(64))
open(os.path.join(out, "h5_corrupt_chunk.h5"), "wb").write(blob)
blob = open(os.path.join(out, "h5_big_for_truncation.h5"), "rb").read()
open(os.path.join(out, "h5_truncated.h5"), "wb").write(blob[: len(blob) // 2])

# --- NetCDF -------------------------------------------------------------------------------------
NC_FORMATS = ["NETCDF3_CLASSIC", "NETCDF3_64BIT_OFFSET", "NETCDF4", "NETCDF4_CLASSIC"]
CLASSIC_TYPES = ["i1", "i2", "i4", "f4", "f8"]
NC4_TYPES = ["u1", "u2", "u4", "i8", "u8", "f4", "f8", "i2"]
for i in range(12):
    fmt = NC_FORMATS[i % 4]
    nc4 = fmt == "NETCDF4"
    types = NC4_TYPES if nc4 else CLASSIC_TYPES
    dtype = types[i % len(types)]
    steps = int(rng.integers(1, 4))
    nz, ny, nx = (int(v) for v in rng.integers(2, 11, size=3))
    fname = "nc_%02d.nc" % i
    d = netCDF4.Dataset(os.path.join(out, fname), "w", format=fmt)
    time_name = "time" if i % 3 else "Time"
    unlimited = i % 2 == 0
    d.createDimension(time_name, None if unlimited else steps)
    d.createDimension("z", nz)
    d.createDimension("y_stag", ny)
    d.createDimension("x", nx)
    # Coordinates: x ascending uniform, y descending uniform, z not uniform (ignored).
    x0, dx = float(rng.uniform(-50, 50)), float(rng.uniform(0.1, 3))
    y0, dy = float(rng.uniform(-50, 50)), float(rng.uniform(0.1, 3))
    cx = d.createVariable("x", "f8", ("x",))
    cx[:] = x0 + dx * np.arange(nx)
    cy = d.createVariable("y_stag", "f4", ("y_stag",))
    cy[:] = (y0 - dy * np.arange(ny)).astype("f4")
    cz = d.createVariable("z", "f8", ("z",))
    cz[:] = np.cumsum(np.arange(1, nz + 1) ** 2)
    kw = {}
    if nc4:
        kw = dict(zlib=bool(i % 2 == 0), shuffle=bool(i % 4 == 2), fletcher32=bool(i % 3 == 0),
                  chunksizes=(1, int(rng.integers(1, nz + 1)), int(rng.integers(1, ny + 1)),
                              int(rng.integers(1, nx + 1))))
    v = d.createVariable("field", dtype, (time_name, "z", "y_stag", "x"), fill_value=False, **kw)
    v.set_auto_maskandscale(False)
    vals = random_values(dtype, (steps, nz, ny, nx))
    # netCDF4 masks NetCDF's default fill value of any type; the reader only that of floats.
    vals[vals == netCDF4.default_fillvals[np.dtype(dtype).str[1:]]] = 0
    v[:] = vals
    d.close()
    d = netCDF4.Dataset(os.path.join(out, fname))
    back = d["field"][:]
    back = np.ma.filled(back.astype(np.result_type(back.dtype, np.float32))
                        if np.ma.is_masked(back) else np.asarray(back), np.nan)
    d.close()
    yflip_origin = float(np.float32(y0))
    zc = np.cumsum(np.arange(1, nz + 1) ** 2)  # two points are uniform, more are not
    record(fname, None, None, np.asarray(back), spacing=(dx, float(np.float32(dy)),
                                                         zc[1] - zc[0] if nz == 2 else 1),
           origin=(x0, yflip_origin, zc[0] if nz == 2 else 0), flips=(0, 1, 0))

# Packed int16 with scale/offset and _FillValue; a float with missing_value; a 2D-in-time field.
for fmt, fname in [("NETCDF4", "nc_packed4.nc"), ("NETCDF3_64BIT_OFFSET", "nc_packed3.nc")]:
    d = netCDF4.Dataset(os.path.join(out, fname), "w", format=fmt)
    d.createDimension("time", None)
    d.createDimension("lev", 5)
    d.createDimension("lat", 6)
    d.createDimension("lon", 7)
    p = d.createVariable("packed", "i2", ("time", "lev", "lat", "lon"), fill_value=-32767)
    p.scale_factor = np.float64(0.01)
    p.add_offset = np.float64(273.15)
    p.set_auto_maskandscale(False)
    raw = rng.integers(-30000, 30000, size=(2, 5, 6, 7), dtype="i2")
    raw.flat[rng.choice(raw.size, 9, replace=False)] = -32767
    p[:] = raw
    m = d.createVariable("surface", "f4", ("time", "lat", "lon"))
    m.missing_value = np.float32(-999)
    m.set_auto_maskandscale(False)
    s = random_values("f4", (2, 6, 7))
    s[0, 1, :3] = -999
    m[:] = s
    # valid_range on int16, valid_max on a double: values outside are missing, as netCDF4 masks.
    r = d.createVariable("ranged", "i2", ("time", "lev", "lat", "lon"), fill_value=False)
    r.valid_range = np.array([-100, 100], "i2")
    r.set_auto_maskandscale(False)
    r[:] = rng.integers(-150, 150, size=(2, 5, 6, 7), dtype="i2")
    c = d.createVariable("capped", "f8", ("time", "lev", "lat", "lon"), fill_value=False)
    c.valid_max = np.float64(500.0)
    c.set_auto_maskandscale(False)
    c[:] = random_values("f8", (2, 5, 6, 7))
    d.close()
    d = netCDF4.Dataset(os.path.join(out, fname))
    back = np.ma.filled(d["packed"][:].astype("f8"), np.nan).astype("f4")
    back2 = np.ma.filled(d["surface"][:].astype("f4"), np.nan)
    back3 = np.ma.filled(d["ranged"][:].astype("f4"), np.nan)
    back4 = np.ma.filled(d["capped"][:].astype("f4"), np.nan)
    assert np.isnan(back3).any() and np.isnan(back4).any()
    d.close()
    record(fname, "packed", None, back)
    record(fname, "surface", None, back2[:, np.newaxis])
    record(fname, "ranged", None, back3)
    record(fname, "capped", None, back4)

# A classic header larger than the reader's first 64 KiB (a 300 KB history attribute).
d = netCDF4.Dataset(os.path.join(out, "nc_bigheader.nc"), "w", format="NETCDF3_CLASSIC")
d.history = "x" * 300000
for n, k in (("z", 3), ("y", 4), ("x", 5)):
    d.createDimension(n, k)
v = d.createVariable("v", "f4", ("z", "y", "x"), fill_value=False)
v.set_auto_maskandscale(False)
big = random_values("f4", (3, 4, 5))
v[:] = big
d.close()
record("nc_bigheader.nc", None, None, big)

# A series of NetCDF files, one step each, in their own folder.
os.makedirs(os.path.join(out, "nc_series"), exist_ok=True)
steps = [random_values("f4", (3, 4, 5)) for _ in range(3)]
for k, s in enumerate(steps):
    d = netCDF4.Dataset(os.path.join(out, "nc_series", "step_%d.nc" % (k * 5)), "w")
    d.createDimension("z", 3)
    d.createDimension("y", 4)
    d.createDimension("x", 5)
    d.createVariable("rho", "f4", ("z", "y", "x"))[:] = s
    d.close()
np.stack(steps).astype("<f4").tofile(os.path.join(out, "nc_series_truth.bin"))

# Two 3D variables: ambiguous without --array; a truncated classic and NetCDF-4 file.
d = netCDF4.Dataset(os.path.join(out, "nc_multi.nc"), "w", format="NETCDF3_CLASSIC")
for n, k in [("z", 3), ("y", 4), ("x", 5)]:
    d.createDimension(n, k)
d.createVariable("U", "f4", ("z", "y", "x"))[:] = 1
d.createVariable("V", "f4", ("z", "y", "x"))[:] = 2
d.createVariable("name", "S1", ("x",))
d.close()
for fmt, fname in [("NETCDF3_CLASSIC", "nc_truncated3.nc"), ("NETCDF4", "nc_truncated4.nc")]:
    p = os.path.join(out, "full_" + fname)
    d = netCDF4.Dataset(p, "w", format=fmt)
    for n, k in [("z", 16), ("y", 32), ("x", 32)]:
        d.createDimension(n, k)
    d.createVariable("v", "f4", ("z", "y", "x"))[:] = random_values("f4", (16, 32, 32))
    d.close()
    blob = open(p, "rb").read()
    open(os.path.join(out, fname), "wb").write(blob[: len(blob) * 2 // 3])

with open(os.path.join(out, "manifest.txt"), "w") as f:
    f.write("\n".join(manifest) + "\n")
