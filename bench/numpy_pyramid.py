#!/usr/bin/python3
"""numpy baseline for `hybon build` throughput: a plain 2x2x2 mean pyramid (edge-padded for odd
sizes) of a float32 raw volume, timed the same way (input voxels per second).

usage: numpy_pyramid.py RAW X Y Z          (float32 little endian, x fastest)
       numpy_pyramid.py --generate RAW X Y Z   (writes a random test volume first)
"""
import sys
import time

import numpy as np


def pyramid(v):
    levels = 0
    while max(v.shape) > 1:
        pad = [(0, s % 2) for s in v.shape]
        if any(p[1] for p in pad):
            v = np.pad(v, pad, mode="edge")
        z, y, x = v.shape
        v = v.reshape(z // 2, 2, y // 2, 2, x // 2, 2).mean(axis=(1, 3, 5), dtype=np.float32)
        levels += 1
    return levels + 1


def main():
    args = sys.argv[1:]
    if args and args[0] == "--generate":
        path, x, y, z = args[1], int(args[2]), int(args[3]), int(args[4])
        rng = np.random.default_rng(1)
        rng.random((z, y, x), dtype=np.float32).tofile(path)
        args = args[1:]
    path, x, y, z = args[0], int(args[1]), int(args[2]), int(args[3])
    t0 = time.perf_counter()
    v = np.fromfile(path, dtype="<f4").reshape(z, y, x)
    levels = pyramid(v)
    dt = time.perf_counter() - t0
    print(f"numpy mean pyramid: {x}x{y}x{z}, {levels} levels, {dt:.3f} s, "
          f"{x * y * z / dt:.3g} input voxels/s")


if __name__ == "__main__":
    main()
