#!/usr/bin/python3
"""Independent check and timing baseline for `volstream analyze`: the same counts with numpy.

Usage: bench/analyze_numpy.py SERIES_DIR PREFIX [--lambda 0.003,0.01,0.03] [--bins 100]
SERIES_DIR holds attached-header raw NRRD files (as `volstream generate plumes` writes them);
PREFIX is the --csv prefix volstream analyze wrote. Prints numpy's time and whether every count
in PREFIX_coherence.csv and PREFIX_histogram.csv matches. Needs Debian's python3-numpy.
"""
import argparse
import csv
import os
import re
import sys
import time

import numpy as np

TYPES = {"float": np.float32, "double": np.float64, "uchar": np.uint8, "uint8": np.uint8,
         "short": np.int16, "int16": np.int16, "ushort": np.uint16, "uint16": np.uint16}


def natural_key(s):
    return [int(p) if p.isdigit() else p for p in re.split(r"(\d+)", s)]


def read_nrrd(path):
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"\n\n") + 2
    header = data[:end].decode()
    fields = dict(line.split(": ", 1) for line in header.splitlines()[1:] if ": " in line)
    if fields.get("encoding", "raw") != "raw":
        sys.exit(f"{path}: only raw NRRD is supported by this script")
    dtype = np.dtype(TYPES[fields["type"].strip()])
    if fields.get("endian", "little").strip() == "big":
        dtype = dtype.newbyteorder(">")
    return np.frombuffer(data, dtype=dtype, offset=end).astype(np.float64)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("series")
    ap.add_argument("prefix")
    ap.add_argument("--lambda", dest="lambdas", default="0.003,0.01,0.03")
    ap.add_argument("--bins", type=int, default=100)
    a = ap.parse_args()
    lambdas = [float(x) for x in a.lambdas.split(",")]
    files = sorted((f for f in os.listdir(a.series) if f.endswith(".nrrd")), key=natural_key)
    paths = [os.path.join(a.series, f) for f in files]

    t0 = time.perf_counter()
    lo, hi = np.inf, -np.inf
    for p in paths:  # the range scan, as volstream does it
        v = read_nrrd(p)
        fin = v[np.isfinite(v)]
        lo, hi = min(lo, fin.min()), max(hi, fin.max())
    changed, hist = {}, {}
    prev = None
    for t, p in enumerate(paths):
        cur = read_nrrd(p)
        fin = cur[np.isfinite(cur)]
        hist[t] = np.histogram(fin, bins=a.bins, range=(lo, hi))[0]
        if prev is not None:
            d = np.abs(cur - prev)
            for lam in lambdas:
                changed[(t, lam)] = int(np.count_nonzero(d > lam * (hi - lo)))
        prev = cur
    seconds = time.perf_counter() - t0

    bad = 0
    with open(a.prefix + "_coherence.csv") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        key = (int(r["t"]), float(r["lambda"]))
        if changed.get(key) != int(r["changed_voxels"]):
            bad += 1
    if len(rows) != len(changed):
        bad += 1
    with open(a.prefix + "_histogram.csv") as f:
        hrows = list(csv.DictReader(f))
    for r in hrows:
        if hist[int(r["t"])][int(r["bin"])] != int(r["count"]):
            bad += 1
    nbytes = sum(os.path.getsize(p) for p in paths)
    print(f"numpy: {len(paths)} steps, {seconds:.2f} s ({2 * nbytes / seconds / 1e6:.0f} MB/s of file bytes, two reads)")
    print(f"counts: {len(rows)} coherence rows, {len(hrows)} histogram rows, {bad} mismatches")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
