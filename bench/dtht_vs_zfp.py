#!/usr/bin/python3
"""DTHT with quantized values against zfp alone at the same total bound, in the same run.

For each real series (ttk_viscous_fingers_run01, ttk_isabel_velmag in ../shared/data): builds
`volstream dtht build --lambda L --codec quantize` at several codec shares T of the bound, plus the
lossless store, and compresses every step with zfpy (Debian python3-zfpy) at fixed accuracy
tolerance L x range (the series' global range, as DTHT uses), as float32 like DTHT. Prints store
bytes, % of the float32 series, the ratio to zfp, build time, and the measured max |f - c| of the
store's extracted steps.

    /usr/bin/python3 bench/dtht_vs_zfp.py [BUILD_DIR] [--lambda 0.01] [--check-steps 4]
"""
import argparse
import glob
import json
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np
import zfpy
from vtk.util.numpy_support import vtk_to_numpy
import vtk


def read_vti(path):
    r = vtk.vtkXMLImageDataReader()
    r.SetFileName(path)
    r.Update()
    img = r.GetOutput()
    arr = img.GetPointData().GetArray(0)
    nx, ny, nz = img.GetDimensions()
    return vtk_to_numpy(arr).astype(np.float32).reshape(nz, ny, nx)


def read_nrrd_f32(path):
    with open(path, "rb") as f:
        data = f.read()
    head, _, body = data.partition(b"\n\n")
    sizes = [int(v) for v in re.search(rb"sizes: ([0-9 ]+)", head).group(1).split()]
    return np.frombuffer(body, dtype="<f4").reshape(sizes[2], sizes[1], sizes[0])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("build", nargs="?", default=os.path.join(os.path.dirname(__file__), "..", "build"))
    ap.add_argument("--lambda", dest="lam", type=float, default=0.01)
    ap.add_argument("--shares", default="0.25,0.5,0.75,0.95",
                    help="codec shares T / (L x range) to build")
    ap.add_argument("--brick", default="32", help="leaf brick edge(s), comma separated")
    ap.add_argument("--check-steps", type=int, default=4, help="steps extracted to check the bound")
    ap.add_argument("--data", default=os.environ.get(
        "VOLSTREAM_DATA_DIR", os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")))
    args = ap.parse_args()
    exe = os.path.join(args.build, "apps", "volstream")
    results = []
    for name in ("ttk_viscous_fingers_run01", "ttk_isabel_velmag"):
        folder = os.path.join(args.data, name)
        files = sorted(glob.glob(os.path.join(folder, "*.vti")))
        if not files:
            print(f"{name}: not found under {args.data}, skipped")
            continue
        steps = [read_vti(f) for f in files]
        finite = [s[np.isfinite(s)] for s in steps]
        lo = min(float(s.min()) for s in finite)
        hi = max(float(s.max()) for s in finite)
        raw = sum(s.size * 4 for s in steps)
        tol = args.lam * (hi - lo)
        t0 = time.perf_counter()
        zbytes = sum(len(zfpy.compress_numpy(np.ascontiguousarray(s), tolerance=tol)) for s in steps)
        zsec = time.perf_counter() - t0
        zerr = max(float(np.max(np.abs(zfpy.decompress_numpy(
            zfpy.compress_numpy(np.ascontiguousarray(s), tolerance=tol)) - s))) for s in steps)
        print(f"\n{name}: {len(steps)} steps of {steps[0].shape[::-1]}, range [{lo:.6g}, {hi:.6g}], "
              f"raw float32 {raw} bytes")
        print(f"  zfp tolerance {tol:.6g}: {zbytes} bytes = {100 * zbytes / raw:.2f}% of raw, "
              f"{zsec:.2f} s, max error {zerr:.6g}")
        with tempfile.TemporaryDirectory() as tmp:
            lst = os.path.join(tmp, "list.txt")
            with open(lst, "w") as f:
                f.write("\n".join(files) + "\n")
            configs = [(int(b), "blosc-zstd", None) for b in args.brick.split(",")]
            configs += [(int(b), "quantize", float(s)) for b in args.brick.split(",")
                        for s in args.shares.split(",")]
            for brick, codec, share in configs:
                store = os.path.join(tmp, "s.dtht")
                cmd = [exe, "dtht", "build", lst, "-o", store, "--lambda", str(args.lam),
                       "--codec", codec, "--brick", str(brick)]
                if share is not None:
                    cmd += ["--tolerance", f"{share * args.lam * 100:.6g}%"]
                t0 = time.perf_counter()
                out = subprocess.run(cmd, capture_output=True, text=True)
                sec = time.perf_counter() - t0
                if out.returncode != 0:
                    print(f"  {codec} share {share}: FAILED {out.stderr.strip()}")
                    continue
                size = os.path.getsize(store)
                info = json.loads(subprocess.run([exe, "info", store, "--json"], capture_output=True,
                                                 text=True, check=True).stdout)
                worst = 0.0
                pick = np.linspace(0, len(steps) - 1, min(args.check_steps, len(steps))).astype(int)
                for t in sorted(set(pick.tolist())):
                    e = os.path.join(tmp, "e.nrrd")
                    subprocess.run([exe, "dtht", "extract", store, "--time", str(t), "-o", e],
                                   capture_output=True, check=True)
                    c = read_nrrd_f32(e)
                    m = np.isfinite(steps[t])
                    worst = max(worst, float(np.max(np.abs(c[m].astype(np.float64) - steps[t][m]))))
                label = (codec if share is None else f"quantize T={share:g}L") + f" B={brick}"
                print(f"  {label:24s} {size:>11d} bytes = {100 * size / raw:6.2f}% of raw, "
                      f"{size / zbytes:5.2f}x zfp, build {sec:6.2f} s (wall, incl. range scan), "
                      f"max |f-c| {worst:.6g} ({100 * worst / (hi - lo):.3f}% of range; "
                      f"bound {info['split']['bound']:.6g})")
                results.append(dict(series=name, config=label, bytes=size, raw=raw, zfp=zbytes,
                                    seconds=sec, max_error=worst))
    json.dump(results, sys.stderr)


if __name__ == "__main__":
    main()
