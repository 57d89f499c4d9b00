#!/usr/bin/python3
"""An orbit of N views around a HYBON store under a small memory budget, with the next view's
bricks prefetched between frames (Renderer.prefetch_view) against without (issue 15, not for CI).

Each view is drawn after a pause (the time an application spends between frames: showing the
image, waiting for the user); with prefetch, prefetch_view(next camera) is called right after a
frame, so that its reads run during the pause. Before every pause the store is evicted from the
page cache (posix_fadvise DONTNEED): every view reads from the disk, as it would for a store far
larger than memory. Both orbits run in the same process run, interleaved round by round; the
first view of each orbit (kernels compiled, nothing resident) is not counted.

usage: render_prefetch_orbit.py STORE [--level 2] [--budget 256M] [--views 36] [--pause-ms 1000]
       [--image 512] [--rounds 1] [--zoom 1.0] [--no-evict]
"""
import argparse
import math
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "build", "python"))
import volstream  # noqa: E402


def evict(path):
    fd = os.open(path, os.O_RDONLY)
    os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
    os.close(fd)


def disk_rate(path, nbytes=1 << 30):
    """MB/s of a cold sequential read of the store's first `nbytes`."""
    evict(path)
    t0 = time.perf_counter()
    with open(path, "rb", buffering=0) as f:
        left = nbytes
        while left > 0:
            b = f.read(min(8 << 20, left))
            if not b:
                break
            left -= len(b)
    dt = time.perf_counter() - t0
    evict(path)
    return (nbytes - left) / dt / 1e6


def orbit_cameras(cam, views, zoom):
    """`views` eyes evenly around the up axis through the centre (Rodrigues' rotation), the
    distance divided by `zoom`."""
    c = np.array(cam["center"], float)
    up = np.array(cam["up"], float)
    up /= np.linalg.norm(up)
    offset = (np.array(cam["eye"], float) - c) / zoom
    proj = {k: cam[k] for k in ("fov", "ortho_height") if k in cam}
    out = []
    for i in range(views + 1):  # the last is the first again: N views after the first
        th = 2 * math.pi * i / views
        e = (offset * math.cos(th) + np.cross(up, offset) * math.sin(th)
             + up * np.dot(up, offset) * (1 - math.cos(th)))
        out.append(dict(eye=list(c + e), center=list(c), up=list(up), **proj))
    return out


def run_orbit(scene, budget, cams, pause, prefetch, store, do_evict):
    r = volstream.Renderer(scene, memory_budget=budget)
    img = np.empty(r.image_shape, np.float32)
    r.set_camera(**cams[0])
    r.render(out=img)  # compiles the kernels and reads the first view: not counted
    rows = []
    for cam in cams[1:]:
        if do_evict:
            evict(store)
        p = r.prefetch_view(**cam) if prefetch else None
        time.sleep(pause)
        r.set_camera(**cam)
        r.render(out=img)
        s = r.stats
        rows.append({"ms": s["frame_ms"], "read": s["storage_bytes_read"],
                     "staged": s["bytes_read"], "bricks": s["bricks_visited"],
                     "ahead": p["bytes"] if p else 0, "prefetch_ms": p["ms"] if p else 0.0,
                     "resident": p["resident"] if p else 0,
                     "rss": s["memory"]["total"]})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("store")
    ap.add_argument("--level", type=int, default=2)
    ap.add_argument("--budget", default="256M")
    ap.add_argument("--views", type=int, default=36)
    ap.add_argument("--pause-ms", type=float, default=1000.0)
    ap.add_argument("--image", type=int, default=512)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--zoom", type=float, default=1.0)
    ap.add_argument("--no-evict", action="store_true")
    a = ap.parse_args()

    h = volstream.hybon.open(a.store)
    lo, hi = h.value_range
    rng = hi - lo
    tf = [[lo, 0, 0, 0, 0], [lo + 0.35 * rng, 0.2, 0.5, 0.9, 0.0],
          [lo + 0.6 * rng, 0.9, 0.6, 0.2, 0.1], [hi, 1, 1, 1, 0.4]]
    scene = {"data": a.store, "image": {"width": a.image, "height": a.image,
                                        "background": [0, 0, 0, 1]},
             "transfer_function": {"points": tf}, "distribution": "gaussian",
             "level": a.level}
    cam = volstream.Renderer(scene, memory_budget=a.budget).camera  # the auto-fit camera
    cams = orbit_cameras(cam, a.views, a.zoom)
    disk = disk_rate(a.store)
    print(f"# store {a.store}: {os.path.getsize(a.store) / 2**30:.2f} GiB, level {a.level}, "
          f"budget {a.budget}, {a.image}x{a.image}, {a.views} views of {360 / a.views:g} deg, "
          f"pause {a.pause_ms:g} ms, zoom {a.zoom:g}, "
          f"{'evicted before every view' if not a.no_evict else 'page cache kept'}")
    print(f"# disk cold read: {disk:.0f} MB/s; machine: {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f}")
    results = {False: [], True: []}
    for rnd in range(a.rounds):
        for prefetch in (False, True):
            results[prefetch] += run_orbit(scene, a.budget, cams, a.pause_ms / 1e3, prefetch,
                                           a.store, not a.no_evict)
    print("| prefetch | views | frame ms median | mean | p90 | read in frames MiB/view "
          "| prefetched MiB/view | bricks/view |")
    print("|---|---|---|---|---|---|---|---|")
    for prefetch in (False, True):
        rows = results[prefetch]
        ms = sorted(r["ms"] for r in rows)
        p90 = ms[min(len(ms) - 1, int(0.9 * len(ms)))]
        print(f"| {'next view' if prefetch else 'none'} | {len(rows)} | "
              f"{statistics.median(ms):.0f} | {statistics.mean(ms):.0f} | {p90:.0f} | "
              f"{statistics.mean(r['read'] for r in rows) / 2**20:.1f} | "
              f"{statistics.mean(r['ahead'] for r in rows) / 2**20:.1f} | "
              f"{statistics.mean(r['bricks'] for r in rows):.0f} |")
    base = statistics.median(r["ms"] for r in results[False])
    ahead = statistics.median(r["ms"] for r in results[True])
    print(f"# median frame with prefetch / without: {ahead / base:.2f}; prefetch_view call "
          f"median {statistics.median(r['prefetch_ms'] for r in results[True]):.1f} ms; "
          f"load after {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
