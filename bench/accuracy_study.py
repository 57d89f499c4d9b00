#!/usr/bin/python3
"""Accuracy of the coarse levels (thesis Fig. 4.26-4.28): per voxel of levels 1-4, how far the
mean and the Gaussian summaries are from the full filter-weighted histogram of the level-0 samples
(the ground truth), as distributions and as colours under a low- and a high-frequency transfer
function, for box / tent / cubic filters; next to the time a frame of each level costs.

Usage: /usr/bin/python3 bench/accuracy_study.py VOLSTREAM OUT_DIR INPUT [INPUT...] [--crop 128]
Each input is cropped to its central CROP^3 voxels (full-histogram mode is for <= 128^3) through
`volstream hybon extract --level 0`. Writes OUT_DIR/accuracy.csv and OUT_DIR/accuracy_<name>.png.

Colour error: RMSE over non-background voxels of the premultiplied RGBA (alpha = opacity of one
level-0 voxel length) against histogram mode, sum_j V(j) H(j). Distribution error: RMSE over bins
of the 256-bin probability vectors (mean mode: all mass in the bin of mu; Gaussian: N(mu, sigma)
integrated over each bin, renormalised over the range).
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
from scipy.special import erf  # Debian python3-scipy

import nrrd_raw  # bench/nrrd_raw.py, next to this script

BINS = 256


def run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit("failed: %s\n%s" % (" ".join(cmd), r.stderr))
    return r.stdout


def transfer_functions(lo, hi):
    r = hi - lo
    low = [[lo, 0.1, 0.2, 1.0, 0.0], [lo + 0.5 * r, 0.2, 0.9, 0.3, 0.08], [hi, 1.0, 0.3, 0.1, 0.3]]
    high = [[lo, 0, 0, 0, 0]]
    for k, c in enumerate([0.15, 0.3, 0.45, 0.6, 0.75]):
        col = [[1, 0.3, 0.1], [0.2, 0.9, 0.3], [0.2, 0.4, 1.0]][k % 3]
        high += [[lo + (c - 0.01) * r] + col + [0.0], [lo + c * r] + col + [0.5],
                 [lo + (c + 0.01) * r] + col + [0.0]]
    high += [[hi, 0, 0, 0, 0]]
    return {"low": low, "high": high}


def tf_table(points, lo, hi):
    """Premultiplied RGBA at the bin centres (what histogram mode weights)."""
    p = np.array(points, dtype=np.float64)
    centres = lo + (np.arange(BINS) + 0.5) * (hi - lo) / BINS
    ch = [np.interp(centres, p[:, 0], p[:, i]) for i in range(1, 5)]
    a = ch[3]
    return np.stack([ch[0] * a, ch[1] * a, ch[2] * a, a], axis=1)


def gaussian_weights(mu, sigma, lo, hi):
    """N(mu, sigma) over each bin, renormalised over [lo, hi]; sigma = 0: the bin of mu."""
    edges = lo + np.arange(BINS + 1) * (hi - lo) / BINS
    out = np.zeros((mu.size, BINS), dtype=np.float64)
    pos = sigma > 0
    if pos.any():
        z = (edges[None, :] - mu[pos, None]) / sigma[pos, None]
        cdf = 0.5 * (1.0 + erf(z / math.sqrt(2.0)))
        w = np.diff(cdf, axis=1)
        s = w.sum(axis=1, keepdims=True)
        out[pos] = w / np.where(s > 0, s, 1.0)
    zero = ~pos
    if zero.any():
        b = np.clip(((mu[zero] - lo) / (hi - lo) * BINS).astype(int), 0, BINS - 1)
        out[np.nonzero(zero)[0], b] = 1.0
    return out


def mean_weights(mu, lo, hi):
    out = np.zeros((mu.size, BINS))
    b = np.clip(((mu - lo) / (hi - lo) * BINS).astype(int), 0, BINS - 1)
    out[np.arange(mu.size), b] = 1.0
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("volstream")
    ap.add_argument("out")
    ap.add_argument("inputs", nargs="+")
    ap.add_argument("--crop", type=int, default=128)
    ap.add_argument("--levels", default="1,2,3,4")
    ap.add_argument("--filters", default="box,tent,cubic")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    vs = a.volstream
    levels = [int(x) for x in a.levels.split(",")]
    rows = []
    for inp in a.inputs:
        name = os.path.basename(inp).split(".")[0]
        work = os.path.join(a.out, name)
        os.makedirs(work, exist_ok=True)
        run([vs, "hybon", "build", inp, "-o", work + "/full.hybon"])
        run([vs, "hybon", "extract", work + "/full.hybon", "--level", "0", "-o", work + "/full"])
        vol = nrrd_raw.read(work + "/full_mu.nrrd")
        c = [max(0, (n - a.crop) // 2) for n in vol.shape]
        crop = vol[c[0]:c[0] + a.crop, c[1]:c[1] + a.crop, c[2]:c[2] + a.crop]
        nrrd_raw.write(work + "/crop.nrrd", crop)
        finite = crop[np.isfinite(crop)]
        lo, hi = float(finite.min()), float(finite.max())
        tfs = transfer_functions(lo, hi)
        tables = {k: tf_table(v, lo, hi) for k, v in tfs.items()}
        for filt in a.filters.split(","):
            store = "%s/%s.hybon" % (work, filt)
            run([vs, "hybon", "build", work + "/crop.nrrd", "-o", store, "--filter", filt])
            for level in levels:
                pre = "%s/%s_l%d" % (work, filt, level)
                run([vs, "hybon", "extract", store, "--level", str(level), "-o", pre])
                run([vs, "hybon", "extract", store, "--level", str(level), "--histogram", "-o", pre])
                mu = nrrd_raw.read(pre + "_mu.nrrd").ravel().astype(np.float64)
                sg = nrrd_raw.read(pre + "_sigma.nrrd").ravel().astype(np.float64)
                hist = nrrd_raw.read(pre + "_hist.nrrd").reshape(-1, BINS).astype(np.float64)
                ok = np.isfinite(mu) & (hist.sum(axis=1) > 0)
                mu, sg, hist = mu[ok], np.nan_to_num(sg[ok]), hist[ok]
                hist /= hist.sum(axis=1, keepdims=True)
                err = {}
                for mode in ("mean", "gaussian"):
                    dist_sq, col = 0.0, {k: 0.0 for k in tables}
                    for s in range(0, mu.size, 20000):  # chunks: voxels x bins doubles
                        m, g, h = mu[s:s + 20000], sg[s:s + 20000], hist[s:s + 20000]
                        w = mean_weights(m, lo, hi) if mode == "mean" else gaussian_weights(m, g, lo, hi)
                        dist_sq += float(((w - h) ** 2).sum())
                        for k, t in tables.items():
                            if mode == "mean":  # V(mu) itself, not the bin's centre value
                                p = np.array(tfs[k])
                                ch = [np.interp(m, p[:, 0], p[:, i]) for i in range(1, 5)]
                                cm = np.stack([ch[0] * ch[3], ch[1] * ch[3], ch[2] * ch[3], ch[3]], 1)
                            else:
                                cm = w @ t
                            col[k] += float(((cm - h @ t) ** 2).sum())
                    err[mode] = (math.sqrt(dist_sq / (mu.size * BINS)),
                                 {k: math.sqrt(v / (mu.size * 4)) for k, v in col.items()})
                # What a frame of this level costs (256x256, both modes).
                ms = {}
                for mode in ("mean", "gaussian"):
                    scene = {"data": store, "image": {"width": 256, "height": 256},
                             "transfer_function": {"points": tfs["low"]},
                             "distribution": mode, "level": level}
                    sp = pre + "_scene.json"
                    json.dump(scene, open(sp, "w"))
                    run([vs, "render", sp, "-o", pre + "_%s.png" % mode, "--stats",
                         pre + "_stats.json", "--repeat", "3", "--cold"])
                    ms[mode] = json.load(open(pre + "_stats.json"))["frame_ms"]
                for mode in ("mean", "gaussian"):
                    d, col = err[mode]
                    rows.append([name, filt, level, mode, "%.3e" % d, "%.3e" % col["low"],
                                 "%.3e" % col["high"], "%.1f" % ms[mode], int(mu.size)])
                print(name, filt, level, rows[-2][3:8], rows[-1][3:8], flush=True)
    with open(os.path.join(a.out, "accuracy.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["dataset", "filter", "level", "mode", "dist_rmse", "rgba_rmse_lowfreq",
                    "rgba_rmse_highfreq", "frame_ms", "voxels"])
        w.writerows(rows)
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return 0
    for name in sorted({r[0] for r in rows}):
        fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
        for filt, style in zip(("box", "tent", "cubic"), ("-", "--", ":")):
            for mode, colr in (("mean", "tab:red"), ("gaussian", "tab:blue")):
                sel = [r for r in rows if r[0] == name and r[1] == filt and r[3] == mode]
                if not sel:
                    continue
                lv = [r[2] for r in sel]
                for i, (col, title) in enumerate(((4, "distribution RMSE"),
                                                  (5, "RGBA RMSE, low-frequency TF"),
                                                  (6, "RGBA RMSE, high-frequency TF"))):
                    ax[i].plot(lv, [float(r[col]) for r in sel], style, color=colr,
                               label="%s %s" % (mode, filt))
                    ax[i].set_title(title)
                    ax[i].set_xlabel("level")
                    ax[i].set_yscale("log")
        ax[0].legend(fontsize=7)
        fig.suptitle("%s: coarse levels vs the full histogram (volstream)" % name)
        fig.tight_layout()
        fig.savefig(os.path.join(a.out, "accuracy_%s.png" % name), dpi=90)
    return 0


if __name__ == "__main__":
    sys.exit(main())
