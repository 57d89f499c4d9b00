#!/usr/bin/python3
"""Reads an OME-Zarr export with zarr-python (an independent reader) for the export test: every
level of the root multiscales (mu) and of sigma/ as raw little-endian float32 (x fastest), and a
summary.json with each array's shape, chunks, dtype, compressor, separator, fill_value and each
dataset's coordinateTransformations.

Usage: read_zarr_export.py STORE OUT_DIR
Exit status 3 when zarr or numpy cannot be imported (the tests then skip)."""
import json
import math
import os
import sys

try:
    import numpy as np
    import zarr
except Exception as e:  # noqa: BLE001 - any import failure means "no reader here"
    print("zarr/numpy not importable: %s" % e, file=sys.stderr)
    sys.exit(3)

store, out = sys.argv[1], sys.argv[2]
root = zarr.open_group(store, mode="r")
summary = {}
for group_name, group in (("mu", root), ("sigma", root["sigma"])):
    ms = group.attrs["multiscales"][0]
    levels = []
    for ds in ms["datasets"]:
        arr = group[ds["path"]]
        np.asarray(arr[...], dtype="<f4").tofile(
            os.path.join(out, "%s_%s.bin" % (group_name, ds["path"])))
        fill = arr.fill_value
        levels.append({
            "path": ds["path"], "shape": list(arr.shape), "chunks": list(arr.chunks),
            "dtype": arr.dtype.str, "compressor": arr.compressor.get_config(),
            "separator": arr._dimension_separator,
            "fill_nan": bool(fill is not None and math.isnan(fill)),
            "transforms": ds["coordinateTransformations"]})
    summary[group_name] = {"axes": ms["axes"], "version": ms["version"], "levels": levels}
with open(os.path.join(out, "summary.json"), "w") as f:
    json.dump(summary, f)
