#!/usr/bin/python3
"""volstream from numpy, as one would in a notebook: a HYBON store from an array (its levels and
sigma), an orbit rendered from the array, and a DTHT series built from arrays with its per-step
playback cost. Figures go to OUT_DIR as PNG.

Usage: PYTHONPATH=build/python /usr/bin/python3 apps/examples/notebook.py OUT_DIR
"""
import math
import os
import sys

import matplotlib

matplotlib.use("Agg")  # a script: no display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import volstream  # noqa: E402


def blobs(shape, centres, t=0.0):
    """Gaussian blobs on a (z, y, x) grid, drifting with t: smooth, with structure at every level."""
    z, y, x = np.meshgrid(*[np.arange(n, dtype=np.float32) for n in shape], indexing="ij")
    f = np.zeros(shape, np.float32)
    for cx, cy, cz, r, w in centres:
        d2 = (x - cx - 6 * t) ** 2 + (y - cy) ** 2 + (z - cz - 3 * t) ** 2
        f += np.float32(w) * np.exp(-d2 / np.float32(2 * r * r))
    return f


def main(out):
    os.makedirs(out, exist_ok=True)
    shape = (64, 80, 96)
    centres = [(35, 40, 30, 14, 1.0), (65, 38, 34, 10, 0.7), (50, 60, 20, 6, 0.5)]
    rng = np.random.default_rng(1)
    vol = blobs(shape, centres) + np.float32(0.02) * rng.standard_normal(shape, np.float32)

    # --- A HYBON store from the array; its levels and sigma ------------------------------------
    store = os.path.join(out, "blobs.hybon")
    s = volstream.hybon.build(vol, store, brick=16)
    print(f"hybon: {s['levels']} levels, {s['bricks']} bricks, {s['store_bytes']} bytes, "
          f"{s['seconds']:.2f} s")
    h = volstream.hybon.open(store)
    shown = range(min(4, h.levels))
    fig, axes = plt.subplots(2, len(shown), figsize=(3.2 * len(shown), 5.6))
    for col, level in enumerate(shown):
        mu, sigma = h.level(level)
        z = mu.shape[0] // 2
        axes[0, col].imshow(mu[z], origin="lower", cmap="viridis")
        axes[0, col].set_title(f"level {level} mu {h.level_dims(level)}")
        axes[1, col].imshow(sigma[z], origin="lower", cmap="magma")
        axes[1, col].set_title(f"level {level} sigma (max {np.nanmax(sigma):.3f})")
        for ax in axes[:, col]:
            ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "levels.png"), dpi=90)
    plt.close(fig)

    # --- An orbit rendered from the array itself -------------------------------------------------
    r = volstream.Renderer({
        "data": vol,
        "image": {"width": 256, "height": 192, "background": [0.05, 0.05, 0.08, 1.0]},
        "transfer_function": {"points": [[0.1, 0.1, 0.2, 1.0, 0.0], [0.5, 0.2, 0.9, 0.4, 0.03],
                                         [1.0, 1.0, 0.3, 0.1, 0.3]]},
        "isosurfaces": [{"value": 0.6, "color": [1, 1, 1, 0.35]}],
    }, brick=16)
    home = r.camera
    cx, cy, cz = home["center"]
    ex, ey, ez = (home["eye"][i] - home["center"][i] for i in range(3))
    frames = []
    frame = np.empty(r.image_shape, np.float32)
    for i in range(8):
        a = 2 * math.pi * i / 8
        r.set_camera(eye=(cx + ex * math.cos(a) - ey * math.sin(a),
                          cy + ex * math.sin(a) + ey * math.cos(a), cz + ez))
        r.render(out=frame)
        frames.append(frame.copy())
        print(f"orbit frame {i}: {r.stats['frame_ms']:.1f} ms, level {r.stats['level']}, "
              f"{r.stats['bricks_visited']} bricks")
    fig, axes = plt.subplots(2, 4, figsize=(12, 4.8))
    for ax, img, i in zip(axes.flat, frames, range(8)):
        ax.imshow(np.clip(img, 0, 1))
        ax.set_title(f"{360 * i // 8} deg")
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(os.path.join(out, "orbit.png"), dpi=90)
    plt.close(fig)

    # --- A DTHT series from arrays, played through time -----------------------------------------
    small = (32, 40, 48)
    steps = [blobs(small, [(c[0] / 2, c[1] / 2, c[2] / 2, c[3] / 2, c[4]) for c in centres],
                   t=0.25 * t) for t in range(16)]
    series = os.path.join(out, "blobs.dtht")
    d = volstream.dtht.build(steps, series, lam=0.01, bins=64, brick=16)
    print(f"dtht: {d['steps']} steps, file {d['file_bytes']} bytes of {d['raw_bytes']} raw")
    store_d = volstream.dtht.open(series)
    lo, hi = store_d.value_range
    rng_q = (lo + 0.2 * (hi - lo), hi)
    rows = {mode: list(store_d.play(0, store_d.steps - 1, range=rng_q, mode=mode))
            for mode in ("differential", "direct")}
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
    for mode, rs in rows.items():
        a1.plot([q["step"] for q in rs], [q["bytes_read"] / 1024 for q in rs], marker="o",
                label=mode)
        a2.plot([q["step"] for q in rs], [q["ms"] for q in rs], marker="o", label=mode)
    a1.set_xlabel("step")
    a1.set_ylabel("KiB read")
    a2.set_xlabel("step")
    a2.set_ylabel("ms")
    a1.legend()
    a1.set_title(f"per-step cost, range [{rng_q[0]:.2f}, {rng_q[1]:.2f}]")
    fig.tight_layout()
    fig.savefig(os.path.join(out, "dtht_cost.png"), dpi=90)
    plt.close(fig)
    c = store_d.extract(8, range=rng_q)
    print(f"step 8: {int(np.count_nonzero(~np.isnan(c)))} active voxels, max |f - c| "
          f"{np.nanmax(np.abs(steps[8] - c)):.4f} (bound {0.01 * (hi - lo):.4f})")
    print(f"figures in {out}: levels.png orbit.png dtht_cost.png")
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 2:
        print(__doc__.strip().splitlines()[-1], file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1]))
