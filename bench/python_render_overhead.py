#!/usr/bin/python3
"""What a frame costs through Python against the same frame through the C++ API (the CLI's
`render --repeat --stats --alpha A`, whose frame_ms is the median of Renderer::render in the same
alpha mode), in one run.

Usage: PYTHONPATH=build/python /usr/bin/python3 bench/python_render_overhead.py
           [--cli build/apps/volstream] [--size 128] [--image 384] [--repeat 15] [--rounds 3] [--out DIR]
Prints one line per case: C++ median ms, Python median wall ms (render(out=...) as called,
straight alpha or premultiplied), Python's own frame_ms median (inside the engine), and the
overhead in percent; each the best of --rounds alternating runs.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import volstream


def volume(n):
    z, y, x = np.meshgrid(*[np.linspace(-1, 1, n, dtype=np.float32)] * 3, indexing="ij")
    f = np.exp(-(x * x + y * y + z * z) * 3) + 0.5 * np.exp(-((x - 0.4) ** 2 + y * y) * 20)
    return np.ascontiguousarray(f.astype(np.float32))


def cli_frame_ms(cli, scene_path, repeat, cold, premultiplied, work):
    stats = os.path.join(work, "stats.json")
    args = [cli, "render", scene_path, "-o", os.path.join(work, "cli.png"), "--repeat",
            str(repeat), "--stats", stats, "--alpha",
            "premultiplied" if premultiplied else "straight"]
    if cold:
        args.append("--cold")
    subprocess.run(args, check=True, capture_output=True)
    with open(stats) as f:
        return json.load(f)["frame_ms"]


def python_frame_ms(scene, repeat, cold, premultiplied):
    r = volstream.Renderer(scene)
    out = np.empty(r.image_shape, np.float32)
    r.render(out=out)  # the first frame, as the CLI's untimed open
    wall, inner = [], []
    for _ in range(repeat):
        if cold:
            r.drop_tiles()
        t0 = time.perf_counter()
        r.render(out=out, premultiplied=premultiplied)
        wall.append(1000 * (time.perf_counter() - t0))
        inner.append(r.stats["frame_ms"])
    return statistics.median(wall), statistics.median(inner)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    default_cli = os.environ.get("VOLSTREAM_CLI", os.path.join("build", "apps", "volstream"))
    p.add_argument("--cli", default=default_cli)
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--image", type=int, default=384)
    p.add_argument("--repeat", type=int, default=15)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--out", default=None)
    a = p.parse_args()
    if os.path.isdir(a.cli):
        a.cli = os.path.join(a.cli, "volstream")
    work = a.out or tempfile.mkdtemp(prefix="vs_pybench_")
    os.makedirs(work, exist_ok=True)
    store = os.path.join(work, "bench.hybon")
    volstream.hybon.build(volume(a.size), store, brick=32)
    scene = {"data": store, "image": {"width": a.image, "height": a.image},
             "transfer_function": {"points": [[0.05, 0.1, 0.2, 1.0, 0.0],
                                              [0.5, 0.2, 0.9, 0.4, 0.03],
                                              [1.0, 1.0, 0.3, 0.1, 0.3]]},
             "distribution": "gaussian"}
    print(f"volume {a.size}^3, image {a.image}^2, {a.repeat} frames per case, "
          f"POCL_AFFINITY={os.environ.get('POCL_AFFINITY')}")
    print(f"{'case':<22} {'C++ ms':>9} {'Python wall ms':>15} {'Python inner ms':>16} "
          f"{'overhead':>9}")
    # The machine may be shared: C++ and Python alternate, and each keeps its best median.
    for level in (0, 1):
        for cold in (True, False):
            for pre in (False, True):
                s = dict(scene, level=level)
                path = os.path.join(work, f"scene{level}.json")
                with open(path, "w") as f:
                    json.dump(s, f)
                cpp, wall, inner = [], [], []
                for _ in range(a.rounds):
                    cpp.append(cli_frame_ms(a.cli, path, a.repeat, cold, pre, work))
                    w, i = python_frame_ms(s, a.repeat, cold, pre)
                    wall.append(w)
                    inner.append(i)
                c, w, i = min(cpp), min(wall), min(inner)
                case = f"L{level} {'cold' if cold else 'warm'} {'premult' if pre else 'straight'}"
                print(f"{case:<22} {c:9.2f} {w:15.2f} {i:16.2f} {100 * (w - c) / c:8.1f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
