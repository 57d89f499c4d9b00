#!/usr/bin/python3
"""HYBON store size as a share of the input for every real static dataset in ../shared/data:
codec none / lz4 / zstd, at epsilon = 0 and at epsilon = a fraction of the value range (uniform
compression). Prints a markdown table (docs/BENCHMARKS.md, HYBON section).

usage: hybon_store_sizes.py VOLSTREAM_BINARY [DATA_DIR] [--eps-fraction 0.01] [--brick 32]
                            [--filter box] [--tmp DIR]
Time series (dataset.json "kind" not starting with "static") are skipped, and so are files
volstream cannot read (listed at the end).
"""
import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile


def run(cmd):
    return subprocess.run(cmd, capture_output=True, text=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("volstream")
    ap.add_argument("data", nargs="?", default=os.path.join(os.path.dirname(__file__),
                                                            "..", "..", "shared", "data"))
    ap.add_argument("--eps-fraction", type=float, default=0.01)
    ap.add_argument("--brick", default="32")
    ap.add_argument("--filter", default="box")
    ap.add_argument("--tmp", default=tempfile.gettempdir())
    a = ap.parse_args()

    rows, skipped = [], []
    for meta_path in sorted(glob.glob(os.path.join(a.data, "*", "dataset.json"))):
        meta = json.load(open(meta_path))
        name = os.path.basename(os.path.dirname(meta_path))
        if not str(meta.get("kind", "")).startswith("static") or not meta.get("files"):
            skipped.append((name, "time series" if "time" in str(meta.get("kind")) else "no file"))
            continue
        path = os.path.join(a.data, meta["files"][0]["file"])
        info = run([a.volstream, "info", path, "--json"])
        if info.returncode != 0:
            skipped.append((name, "format not read: " + os.path.basename(path)))
            continue
        info = json.loads(info.stdout)
        if info.get("time_steps", 1) != 1:
            skipped.append((name, "time series"))
            continue
        raw = info["bytes"]["raw"]
        f32 = 4 * info["voxels_per_step"]
        lo, hi = info["value_range"]
        eps = a.eps_fraction * (hi - lo)
        shares = {}
        for e in (0.0, eps):
            for codec in ("none", "lz4", "zstd"):
                out = os.path.join(a.tmp, f"hybon_sizes_{os.getpid()}.hybon")
                r = run([a.volstream, "hybon", "build", path, "-o", out, "--codec", codec,
                         "--epsilon", repr(e), "--brick", a.brick, "--filter", a.filter])
                if r.returncode != 0:
                    print(f"{name}: hybon build failed: {r.stderr.strip()}", file=sys.stderr)
                    shares = None
                    break
                shares[(e, codec)] = os.path.getsize(out)
                os.remove(out)
            if shares is None:
                break
        if shares is None:
            skipped.append((name, "build failed"))
            continue
        dims = "x".join(str(d) for d in info["dims"])
        rows.append((name, dims, info["type"], raw, f32, [shares[(e, c)] for e in (0.0, eps)
                                                         for c in ("none", "lz4", "zstd")]))
        print(f"done {name}", file=sys.stderr)

    pct = a.eps_fraction * 100
    print(f"Store bytes as a share of the input's raw samples (in their own type); filter "
          f"{a.filter}, brick {a.brick}; ε > 0 is {pct:g}% of each dataset's value range. The "
          f"last column is the ε = 0, codec none store against the input as float32.\n")
    print(f"| dataset | dims | type | input | none | lz4 | zstd | none ε={pct:g}% | lz4 ε={pct:g}% "
          f"| zstd ε={pct:g}% | none vs float32 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, dims, typ, raw, f32, s in rows:
        cells = " | ".join(f"{100.0 * b / raw:.0f}%" for b in s)
        print(f"| {name} | {dims} | {typ} | {raw / 2**20:.1f} MiB | {cells} | "
              f"{100.0 * s[0] / f32:.0f}% |")
    if skipped:
        print("\nSkipped: " + "; ".join(f"{n} ({why})" for n, why in skipped) + ".")


if __name__ == "__main__":
    main()
