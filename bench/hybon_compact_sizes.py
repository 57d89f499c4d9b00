#!/usr/bin/python3
"""HYBON store size against the input's bytes (dims x the size of its own sample type) for every
static dataset in ../shared/data that volstream reads: the default lossless codec and codec none
(box, brick 32), and zfp at --tolerance 0.5% with the largest level-0 error measured against the
input itself (hybon extract, compared voxel by voxel with numpy). Prints a markdown table
(docs/BENCHMARKS.md "Compact stores") and the median over the CT/MRI scans.

usage: hybon_compact_sizes.py VOLSTREAM_BINARY [DATA_DIR] [--tmp DIR] [--tolerance 0.5%]
"""
import argparse
import glob
import json
import os
import statistics
import subprocess
import sys
import tempfile

import numpy as np


def run(cmd):
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(" ".join(map(str, cmd)) + ": " + r.stderr.strip())
    return r.stdout


def read_nrrd(path):
    """The attached-header float NRRDs hybon extract writes (x fastest)."""
    with open(path, "rb") as f:
        data = f.read()
    end = data.index(b"\n\n") + 2
    header = data[:end].decode()
    sizes = [int(v) for v in header.split("sizes:")[1].split("\n")[0].split()]
    assert "type: float" in header and "encoding: raw" in header, header
    return np.frombuffer(data[end:], dtype="<f4").reshape(sizes[::-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("volstream")
    ap.add_argument("data", nargs="?", default=os.path.join(os.path.dirname(__file__), "..",
                                                            "..", "shared", "data"))
    ap.add_argument("--tmp", default=tempfile.gettempdir())
    ap.add_argument("--tolerance", default="0.5%")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(dir=a.tmp)
    rows, skipped = [], []
    for meta_path in sorted(glob.glob(os.path.join(a.data, "*", "dataset.json"))):
        meta = json.load(open(meta_path))
        name = os.path.basename(os.path.dirname(meta_path))
        kind = str(meta.get("kind", ""))
        if not kind.startswith("static") or not meta.get("files"):
            skipped.append(f"{name} (time series)" if "time" in kind else f"{name} (no file)")
            continue
        path = os.path.join(a.data, meta["files"][0]["file"])
        try:
            info = json.loads(run([a.volstream, "info", path, "--json"]))
        except RuntimeError:
            skipped.append(f"{name} (not read)")
            continue
        if info.get("time_steps", 1) != 1:
            skipped.append(f"{name} (time series)")
            continue
        raw = info["bytes"]["raw"]
        lo, hi = info["value_range"]
        sizes = {}
        out = os.path.join(tmp, "s.hybon")
        for label, extra in (("default", []), ("none", ["--codec", "none"]),
                             ("zfp", ["--codec", "zfp", "--tolerance", a.tolerance])):
            run([a.volstream, "hybon", "build", path, "-o", out] + extra)
            sizes[label] = os.path.getsize(out)
            if label == "default":
                store = json.loads(run([a.volstream, "info", out, "--json"]))
        # The zfp store's level 0 against the input (as float64, what the input holds).
        run([a.volstream, "hybon", "extract", out, "--level", "0", "-o",
             os.path.join(tmp, "z")])
        run([a.volstream, "hybon", "build", path, "-o", os.path.join(tmp, "n.hybon"), "--codec",
             "none"])
        run([a.volstream, "hybon", "extract", os.path.join(tmp, "n.hybon"), "--level", "0",
             "-o", os.path.join(tmp, "n")])
        zfp = read_nrrd(os.path.join(tmp, "z_mu.nrrd")).astype(np.float64)
        exact = read_nrrd(os.path.join(tmp, "n_mu.nrrd")).astype(np.float64)
        finite = np.isfinite(exact)
        err = float(np.max(np.abs(zfp[finite] - exact[finite]))) if finite.any() else 0.0
        tol = float(a.tolerance[:-1]) / 100 * (hi - lo) if a.tolerance.endswith("%") \
            else float(a.tolerance)
        rows.append(dict(name=name, dims="x".join(map(str, info["dims"])), type=info["type"],
                         raw=raw, kind=kind, level0=store["sample_types"]["level0"], err=err,
                         tol=tol, **sizes))
        print(f"done {name}", file=sys.stderr)
    print(f"| dataset | dims | type | level 0 | input | default | none | zfp {a.tolerance} "
          f"| zfp max error / bound |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        pct = {k: f"{100.0 * r[k] / r['raw']:.0f}%" for k in ("default", "none", "zfp")}
        print(f"| {r['name']} | {r['dims']} | {r['type']} | {r['level0']} | "
              f"{r['raw'] / 2**20:.1f} MiB | {pct['default']} | {pct['none']} | {pct['zfp']} | "
              f"{r['err']:.3g} / {r['tol']:.3g} |")
    scans = [100.0 * r["default"] / r["raw"] for r in rows if not r["type"].startswith("float")]
    if scans:
        print(f"\nInteger scans ({len(scans)}), default codec: median {statistics.median(scans):.0f}%"
              f", largest {max(scans):.0f}%.")
    if skipped:
        print("Skipped: " + "; ".join(skipped) + ".")


if __name__ == "__main__":
    main()
