#!/usr/bin/python3
"""HYBON codecs on the real data (issue 16): store size as a share of the input's own bytes, build
time and level-0 extraction time for none / lz4 / zstd / blosc-lz4 / blosc-zstd (median of
--runs), then zfp at --tolerance with the largest error measured on levels 0 and 1 against the
codec-none store. Prints markdown tables (docs/BENCHMARKS.md "Codecs (issue 16)").

usage: hybon_codecs.py VOLSTREAM_BINARY [DATA_DIR] [--runs 3] [--brick 32] [--tolerance 0.5%]
                       [--tmp DIR] [--timed NAME,NAME,...]
Sizes are measured on every dataset; build and extraction times (median of --runs) only on the
datasets named by --timed (all when it is absent). Rows are printed as they complete.
Static volumes volstream reads, plus one step of each float series (viscous fingers step 50,
Isabel step 30) and chi_field_chunk as raw float32.
"""
import argparse
import glob
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

LOSSLESS = ("none", "lz4", "zstd", "blosc-lz4", "blosc-zstd")
TYPE_BYTES = {"uint8": 1, "int8": 1, "uint16": 2, "int16": 2, "uint32": 4, "int32": 4,
              "float32": 4, "float64": 8, "uint64": 8, "int64": 8}


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(" ".join(cmd) + ": " + r.stderr.strip())
    return r


def timed(cmd):
    t0 = time.perf_counter()
    run(cmd)
    return time.perf_counter() - t0


def read_nrrd(path):
    b = open(path, "rb").read()
    end = b.index(b"\n\n") + 2
    head = b[:end].decode()
    sizes = [int(s) for s in head.split("sizes: ")[1].split("\n")[0].split()]
    return np.frombuffer(b[end:], dtype="<f4").reshape(sizes[::-1])


def inputs(data):
    out = []
    for meta_path in sorted(glob.glob(os.path.join(data, "*", "dataset.json"))):
        meta = json.load(open(meta_path))
        name = os.path.basename(os.path.dirname(meta_path))
        if str(meta.get("kind", "")).startswith("static") and meta.get("files"):
            path = os.path.join(data, meta["files"][0]["file"])
            flags = []
            if path.endswith(".bov"):
                d = meta["dims_xyz"]
                flags = ["--dims", f"{d[0]},{d[1]},{d[2]}", "--type", "float32"]
            out.append((name, path, flags))
    vf = sorted(glob.glob(os.path.join(data, "ttk_viscous_fingers_run01", "050_*.vti")))
    if vf:
        out.append(("viscous_fingers step 50", vf[0], []))
    isa = os.path.join(data, "ttk_isabel_velmag", "isabel_30.vti")
    if os.path.exists(isa):
        out.append(("isabel step 30", isa, []))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("volstream")
    ap.add_argument("data", nargs="?", default=os.path.join(os.path.dirname(__file__), "..", "..",
                                                            "shared", "data"))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--brick", default="32")
    ap.add_argument("--tolerance", default="0.5%")
    ap.add_argument("--tmp", default=tempfile.gettempdir())
    ap.add_argument("--timed", default="")
    a = ap.parse_args()
    timed_names = set(a.timed.split(",")) if a.timed else None
    vs = a.volstream
    store = os.path.join(a.tmp, f"codecs_{os.getpid()}.hybon")
    ref = os.path.join(a.tmp, f"codecs_{os.getpid()}_ref.hybon")
    pre = os.path.join(a.tmp, f"codecs_{os.getpid()}_x")
    rows, skipped = [], []
    for name, path, flags in inputs(a.data):
        info = subprocess.run([vs, "info", path, "--json"] + flags, capture_output=True, text=True)
        if info.returncode != 0:
            skipped.append(name)
            continue
        info = json.loads(info.stdout)
        inb = info["voxels_per_step"] * TYPE_BYTES.get(info["type"], 4)
        row = {"name": name, "dims": "x".join(map(str, info["dims"])), "type": info["type"],
               "input": inb}
        runs = a.runs if timed_names is None or name in timed_names else 1
        row["timed"] = runs > 1 or a.runs == 1
        for codec in LOSSLESS:
            build = [vs, "hybon", "build", path, "-o", store, "--codec", codec, "--brick",
                     a.brick] + flags
            tb = statistics.median(timed(build) for _ in range(runs))
            size = os.path.getsize(store)
            ex = [vs, "hybon", "extract", store, "--level", "0", "-o", pre]
            te = statistics.median(timed(ex) for _ in range(runs)) if row["timed"] else 0.0
            row[codec] = (size, tb, te)
            if codec == "none":
                os.replace(store, ref)
        build = [vs, "hybon", "build", path, "-o", store, "--codec", "zfp", "--tolerance",
                 a.tolerance, "--brick", a.brick] + flags
        out = run(build).stdout
        tol = float(out.split("tolerance   ")[1].split()[0])
        worst = 0.0
        for level in (0, 1):
            run([vs, "hybon", "extract", ref, "--level", str(level), "-o", pre + "r"])
            run([vs, "hybon", "extract", store, "--level", str(level), "-o", pre + "z"])
            for part in ("mu", "sigma"):
                x = read_nrrd(f"{pre}r_{part}.nrrd").astype(np.float64)
                y = read_nrrd(f"{pre}z_{part}.nrrd").astype(np.float64)
                m = ~np.isnan(x)
                if m.any():
                    worst = max(worst, float(np.max(np.abs(x[m] - y[m]))))
        row["zfp"] = (os.path.getsize(store), tol, worst)
        rows.append(row)
        print(name, json.dumps(row), file=sys.stderr, flush=True)
    for f in (store, ref, pre + "_mu.nrrd", pre + "_sigma.nrrd", pre + "r_mu.nrrd",
              pre + "r_sigma.nrrd", pre + "z_mu.nrrd", pre + "z_sigma.nrrd"):
        if os.path.exists(f):
            os.remove(f)

    def pct(b, n):
        return f"{100.0 * b / n:.0f}%"

    print("| dataset | dims | type | input | " + " | ".join(LOSSLESS) + f" | zfp {a.tolerance} | "
          "zfp max error / tolerance |")
    print("|---|---|---|---|" + "---|" * (len(LOSSLESS) + 2))
    for r in rows:
        cells = [pct(r[c][0], r["input"]) for c in LOSSLESS]
        z = r["zfp"]
        print(f"| {r['name']} | {r['dims']} | {r['type']} | {r['input'] / 2**20:.2f} MiB | " +
              " | ".join(cells) + f" | {pct(z[0], r['input'])} | {z[2]:.3g} / {z[1]:.3g} |")
    print()
    print("| dataset | " + " | ".join(f"{c} build s" for c in LOSSLESS) + " | " +
          " | ".join(f"{c} extract s" for c in LOSSLESS) + " |")
    print("|---|" + "---|" * (2 * len(LOSSLESS)))
    for r in rows:
        if not r["timed"]:
            continue
        print(f"| {r['name']} | " + " | ".join(f"{r[c][1]:.3f}" for c in LOSSLESS) + " | " +
              " | ".join(f"{r[c][2]:.3f}" for c in LOSSLESS) + " |")
    print()
    # Medians over the datasets: size share, and build / extract time relative to codec none.
    print("| codec | median size (CT/MRI) | max size (CT/MRI) | median size (float fields) | "
          "median build time vs none | median extract time vs none |")
    print("|---|---|---|---|---|---|")
    ints = [r for r in rows if r["type"] != "float32" and r["type"] != "float64"]
    flts = [r for r in rows if r["type"] in ("float32", "float64")]
    for c in LOSSLESS:
        si = [r[c][0] / r["input"] for r in ints]
        sf = [r[c][0] / r["input"] for r in flts]
        tb = [r[c][1] / r["none"][1] for r in rows if r["timed"]]
        te = [r[c][2] / r["none"][2] for r in rows if r["timed"]]
        print(f"| {c} | {100 * statistics.median(si):.0f}% | {100 * max(si):.0f}% | "
              f"{100 * statistics.median(sf):.0f}% | {statistics.median(tb):.2f} | "
              f"{statistics.median(te):.2f} |")
    if skipped:
        print("\nSkipped (not read): " + ", ".join(skipped))


if __name__ == "__main__":
    main()
