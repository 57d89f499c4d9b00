#!/usr/bin/env python3
"""volstream's HDF5 and NetCDF readers against h5py and netCDF4 reading the same file.

usage: /usr/bin/python3 bench/readers_vs_libraries.py [--build build] [--size 512] [--rounds 3]
                                                       [--dir DIR] [--chunk 64] [--level 4]

Writes (once, reused) a SIZE^3 float32 volume chunked CHUNK^3 with gzip level LEVEL as HDF5 (h5py)
and NetCDF-4 (netCDF4), reads each file once to put it in the page cache, then times whole-volume
reads into numpy, alternating the readers round by round (best of ROUNDS): h5py `ds[...]`,
netCDF4 `var[:]` (auto-masking off, as the file has no fill attributes) and volstream's Python
module `volstream.open(path).read()` (the C++ reader, GIL released). Checks that all agree.
"""
import argparse
import os
import sys
import time

import numpy as np
import h5py
import netCDF4

ap = argparse.ArgumentParser()
ap.add_argument("--build", default="build")
ap.add_argument("--size", type=int, default=512)
ap.add_argument("--rounds", type=int, default=3)
ap.add_argument("--chunk", type=int, default=64)
ap.add_argument("--level", type=int, default=4)
ap.add_argument("--dir", default=os.path.join(os.environ.get("TMPDIR", "/tmp"),
                                              "volstream-array-bench"))
args = ap.parse_args()

n, c = args.size, args.chunk
os.makedirs(args.dir, exist_ok=True)
tag = "%d_c%d_gz%d" % (n, c, args.level)
h5 = os.path.join(args.dir, "vol_%s.h5" % tag)
nc = os.path.join(args.dir, "vol_%s.nc" % tag)


def volume():
    # A smooth field with a little noise: compresses about as badly as real simulation output.
    z, y, x = np.meshgrid(np.arange(n, dtype="f4"), np.arange(n, dtype="f4"),
                          np.arange(n, dtype="f4"), indexing="ij")
    rng = np.random.default_rng(42)
    v = 100 * np.sin(0.03 * x) * np.cos(0.02 * y + 0.01 * z) + 0.1 * z
    return (v + rng.normal(0, 0.05, size=v.shape)).astype("f4")


if not (os.path.exists(h5) and os.path.exists(nc)):
    v = volume()
    with h5py.File(h5 + ".tmp", "w") as f:
        f.create_dataset("data", data=v, chunks=(c, c, c), compression="gzip",
                         compression_opts=args.level)
    os.replace(h5 + ".tmp", h5)
    d = netCDF4.Dataset(nc + ".tmp", "w", format="NETCDF4")
    for name in ("z", "y", "x"):
        d.createDimension(name, n)
    var = d.createVariable("data", "f4", ("z", "y", "x"), zlib=True, complevel=args.level,
                           chunksizes=(c, c, c), fill_value=False)
    var[:] = v
    d.close()
    os.replace(nc + ".tmp", nc)
    del v

sys.path.insert(0, os.path.join(args.build, "python"))
import volstream  # noqa: E402

for p in (h5, nc):
    with open(p, "rb") as f:
        while f.read(1 << 24):
            pass


def read_h5py():
    with h5py.File(h5, "r") as f:
        return f["data"][...]


def read_netcdf4():
    with netCDF4.Dataset(nc) as d:
        var = d["data"]
        var.set_auto_mask(False)
        return var[:]


def read_volstream(path):
    return lambda: volstream.open(path).read()


readers = [("h5py", "HDF5", read_h5py), ("volstream", "HDF5", read_volstream(h5)),
           ("netCDF4", "NetCDF-4", read_netcdf4), ("volstream", "NetCDF-4", read_volstream(nc))]
best = {}
ref = None
for r in range(args.rounds):
    for name, fmt, fn in readers:
        t0 = time.perf_counter()
        a = fn()
        dt = time.perf_counter() - t0
        if ref is None:
            ref = a
        elif r == 0 and not np.array_equal(a, ref):
            sys.exit("%s on %s read different values" % (name, fmt))
        best[(name, fmt)] = min(best.get((name, fmt), 1e30), dt)
        del a

mb = n ** 3 * 4 / 1e6
print("%d^3 float32, chunks %d^3, gzip level %d; files %.0f MB (HDF5) and %.0f MB (NetCDF-4); "
      "best of %d, os.cpu_count() = %d" % (n, c, args.level, os.path.getsize(h5) / 1e6,
                                          os.path.getsize(nc) / 1e6, args.rounds, os.cpu_count()))
print("| file | reader | seconds | MB/s decoded | vs library |")
print("|---|---|---|---|---|")
for fmt, lib in (("HDF5", "h5py"), ("NetCDF-4", "netCDF4")):
    base = best[(lib, fmt)]
    for name in (lib, "volstream"):
        t = best[(name, fmt)]
        print("| %s | %s | %.3f | %.0f | %.2f |" % (fmt, name, t, mb / t, base / t))
