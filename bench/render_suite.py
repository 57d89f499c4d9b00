#!/usr/bin/python3
"""The renderer's scene suite (issue 15): volumes from 128^3 to 512^3, three transfer-function
families, three views, 512x512, volstream against VTK's CPU ray caster on the same camera,
sampling, opacity unit and image size in the same run.

Usage: xvfb-run -a /usr/bin/python3 bench/render_suite.py [--cli build/apps/volstream]
           [--out DIR] [--volumes ct,sim,big] [--repeat 5] [--vtk-repeat 5] [--quick]
(bench/render_suite.sh runs it under xvfb-run.)

Volumes: `ct` a uint8 CT (../shared/data/bonsai_ct, 256^3; skipped visibly when absent), `sim` a
float32 simulation step (a generated 128^3 plume field), `big` a generated 512^3 plume field.
Transfer functions: `ramp` (opacity rising linearly from the minimum, ParaView's default shape),
`broad` (transparent below 12% of the range), `narrow` (a band of 5% of the range). Views: `front`
and `oblique` (45 degrees azimuth, 35 elevation) perspective with a 30 degree field of view, `top`
orthographic; each frames the volume's bounding sphere.

Timed frames: volstream `render --repeat N --cold` (every frame recomposited from dropped tiles;
bricks stay in memory) median frame_ms; VTK the median of N frames after one untimed first frame,
each a new view (a 0.01 degree turn), so neither side shows a cached image. RMSE: the 8-bit RGB
images (over an opaque black background), in [0, 1] units, against VTK's level-0 image.

Per scene it reports level 0 against VTK (the ratio target), levels 1-2 in mean and Gaussian mode
(exact Gaussian, and the opacity floor 0.002 that trades its accuracy for time) against VTK's
level-0 time and image, an automatic level against its budget over an orbit (share of frames
within 1.25x) and its refinement once the orbit stops, and
per volume a translucent shaded isosurface beside VTK's shaded volume with a transfer-function
spike at the isovalue (outside the ratio target). Writes DIR/suite.csv, DIR/suite.md and a
side-by-side PNG per level-0 scene (volstream left, VTK right). The automatic level is driven through the Python
module (build/python) so that the camera moves every frame; without the module it is skipped.
"""
import argparse
import csv
import json
import math
import os
import statistics
import subprocess
import sys
import time

import matplotlib.image as mpimg
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import nrrd_raw  # noqa: E402  (bench/nrrd_raw.py)

SHARED = os.path.join(HERE, "..", "..", "shared", "data")
OPACITY_FLOOR = 0.002
AUTO_BUDGET_MS = 100.0
AUTO_FRAMES = 24

try:  # the engine's Python module (build/python), for the automatic level's orbit
    sys.path.insert(0, os.path.join(HERE, "..", "build", "python"))
    import volstream
except ImportError:
    volstream = None


def run(args, **kw):
    r = subprocess.run([str(a) for a in args], capture_output=True, text=True, **kw)
    if r.returncode != 0:
        raise SystemExit(f"failed ({r.returncode}): {' '.join(map(str, args))}\n{r.stderr}")
    return r.stdout


def prepare_volumes(cli, out, names):
    """name -> (label, input path) for the volumes asked for; the CT only where it exists."""
    vols = {}
    for name in names:
        if name == "ct":
            path = os.path.join(SHARED, "bonsai_ct", "bonsai.nii.gz")
            if not os.path.exists(path):
                print(f"# ct skipped: {path} not found (../shared/data absent)")
                continue
            vols[name] = ("bonsai CT uint8 256^3", path)
        elif name in ("sim", "big"):
            n = 128 if name == "sim" else 512
            gen = os.path.join(out, f"gen{n}")
            step = os.path.join(gen, "plume_000.nrrd")
            if not os.path.exists(step):
                run([cli, "generate", "plumes", "-o", gen, "--dims", f"{n},{n},{n}", "--steps", "1"])
            vols[name] = (f"plume float32 {n}^3", step)
        else:
            raise SystemExit(f"unknown volume '{name}' (ct, sim, big)")
    return vols


def store_facts(cli, vin, vdir):
    """Builds the store and its level-0 float32 NRRD for VTK; returns geometry and range."""
    store = os.path.join(vdir, "v.hybon")
    if not os.path.exists(store):
        run([cli, "hybon", "build", vin, "-o", store])
    level0 = os.path.join(vdir, "level0_mu.nrrd")
    if not os.path.exists(level0):
        run([cli, "hybon", "extract", store, "--level", "0", "-o", os.path.join(vdir, "level0")])
    info = json.loads(run([cli, "info", store, "--json"]))
    fields, _, _ = nrrd_raw.read_header(level0)
    dims = [int(x) for x in fields["sizes"].split()]
    if "space directions" in fields:
        vecs = [[float(c) for c in v.strip("()").split(",")]
                for v in fields["space directions"].split()]
        spacing = [abs(vecs[i][i]) for i in range(3)]
    else:
        spacing = [float(x) for x in fields.get("spacings", "1 1 1").split()]
    origin = [0.0, 0.0, 0.0]
    if "space origin" in fields:
        origin = [float(c) for c in fields["space origin"].strip("()").split(",")]
    rng = info.get("value_range") or info.get("range")
    return store, level0, dims, spacing, origin, (float(rng[0]), float(rng[1]))


def views(dims, spacing, origin):
    lo = np.array(origin)
    hi = lo + np.array(spacing) * (np.array(dims) - 1)
    c = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2
    d = radius / math.sin(math.radians(15)) * 1.02
    az, el = math.radians(45), math.radians(35)
    oblique = np.array([math.sin(az) * math.cos(el), -math.cos(az) * math.cos(el), math.sin(el)])
    return {
        "front": {"eye": list(c + d * np.array([0, -1, 0])), "center": list(c), "up": [0, 0, 1],
                  "fov": 30},
        "oblique": {"eye": list(c + d * oblique), "center": list(c), "up": [0, 0, 1], "fov": 30},
        "top": {"eye": list(c + d * np.array([0, 0, 1])), "center": list(c), "up": [0, 1, 0],
                "ortho_height": 2 * radius * 1.02},
    }


def transfer_functions(lo, hi):
    r = hi - lo
    return {
        "ramp": [[lo, 0.0, 0.0, 0.0, 0.0], [lo + r / 3, 0.5, 0.3, 0.2, 0.05],
                 [lo + 2 * r / 3, 0.9, 0.7, 0.4, 0.3], [hi, 1.0, 1.0, 0.9, 0.8]],
        "broad": [[lo, 0, 0, 0, 0], [lo + 0.12 * r, 0.2, 0.6, 0.1, 0],
                  [lo + 0.25 * r, 0.3, 0.8, 0.2, 0.05], [lo + 0.5 * r, 0.9, 0.7, 0.3, 0.2],
                  [hi, 1, 1, 1, 0.5]],
        "narrow": [[lo + 0.45 * r, 1, 0.5, 0, 0], [lo + 0.475 * r, 1, 0.5, 0, 0.4],
                   [lo + 0.5 * r, 1, 0.5, 0, 0]],
    }


def write_scene(path, store, camera, tf, level=0, distribution="mean", floor=0.0, isos=None):
    scene = {"data": store, "camera": camera,
             "image": {"width": 512, "height": 512, "background": [0, 0, 0, 1]},
             "transfer_function": {"points": tf}, "distribution": distribution, "level": level,
             "opacity_floor": floor, "isosurfaces": isos or []}
    with open(path, "w") as f:
        json.dump(scene, f)


def volstream_frame(cli, scene, png, stats, repeat):
    run([cli, "render", scene, "-o", png, "--stats", stats, "--repeat", repeat, "--cold"])
    with open(stats) as f:
        return json.load(f)


def vtk_frame(scene, volume, png, repeat, shade=False):
    args = [sys.executable, os.path.join(HERE, "vtk_raycast.py"), scene, volume, "--repeat",
            repeat, "--png", png]
    if shade:
        args.append("--shade")
    return float(run(args).strip().splitlines()[-1].split(",")[0])


def auto_orbit(name, tfn, vn, store, cam, tf, vtk_ms):
    """The automatic level while the camera orbits (2 degrees a frame about the view's up axis
    through the center, every frame a new view), then four frames of the view standing still
    (the level sharpens one step a frame)."""
    scene = {"data": store, "image": {"width": 512, "height": 512, "background": [0, 0, 0, 1]},
             "transfer_function": {"points": tf}, "distribution": "gaussian",
             "level": {"auto": True, "budget_ms": AUTO_BUDGET_MS}, "camera": cam}
    r = volstream.Renderer(scene)
    out = np.empty(r.image_shape, np.float32)
    c = np.array(cam["center"])
    up = np.array(cam["up"], float)
    up /= np.linalg.norm(up)
    offset = np.array(cam["eye"]) - c
    proj = {k: cam[k] for k in ("fov", "ortho_height") if k in cam}
    times, levels = [], []
    for i in range(AUTO_FRAMES + 1):
        th = math.radians(2.0 * i)  # Rodrigues' rotation of the eye about `up`
        e = (offset * math.cos(th) + np.cross(up, offset) * math.sin(th)
             + up * np.dot(up, offset) * (1 - math.cos(th)))
        r.set_camera(eye=list(c + e), center=list(c), up=list(up), **proj)
        r.render(out=out)
        if i > 0:  # the first frame compiles kernels and reads every brick
            times.append(r.stats["frame_ms"])
            levels.append(r.stats["level"])
    refine = []
    for _ in range(4):
        r.render(out=out)
        refine.append(f"{r.stats['level']}:{r.stats['frame_ms']:.0f}ms")
    within = sum(1 for t in times if t <= 1.25 * AUTO_BUDGET_MS) / len(times)
    return {"volume": name, "tf": tfn, "view": vn, "level": "auto", "distribution": "gaussian",
            "opacity_floor": 0.0, "volstream_ms": round(statistics.median(times), 2),
            "vtk_l0_ms": round(vtk_ms, 2),
            "ratio_vs_vtk": round(vtk_ms / statistics.median(times), 3), "rmse_vs_vtk_l0": "",
            "splats": "", "bricks_visited": "", "method": r.stats.get("method", "splat"),
            "auto_levels": "/".join(str(l) for l in sorted(set(levels))),
            "auto_within_1.25x": round(within, 3), "auto_refine": " ".join(refine)}


def rgb(png):
    a = mpimg.imread(png).astype(np.float64)
    return a[..., :3]


def rmse(a, b):
    return float(np.sqrt(((rgb(a) - rgb(b)) ** 2).mean()))


def side_by_side(a, b, out):
    mpimg.imsave(out, np.clip(np.concatenate([rgb(a), rgb(b)], axis=1), 0, 1))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cli", default=os.environ.get("VOLSTREAM_CLI",
                                                    os.path.join(HERE, "..", "build", "apps",
                                                                 "volstream")))
    ap.add_argument("--out", default="/tmp/volstream-render-suite")
    ap.add_argument("--volumes", default="ct,sim,big")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--vtk-repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true",
                    help="front view and the ramp function only, no levels 1-2 (a smoke run)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    print(f"# machine: {os.cpu_count()} cores; load before: {open('/proc/loadavg').read()[:14]}")
    rows = []
    for name, (label, vin) in prepare_volumes(a.cli, a.out, a.volumes.split(",")).items():
        vdir = os.path.join(a.out, name)
        os.makedirs(vdir, exist_ok=True)
        store, level0, dims, spacing, origin, (lo, hi) = store_facts(a.cli, vin, vdir)
        big = dims[0] * dims[1] * dims[2] > 200 ** 3
        vtk_repeat = max(2, a.vtk_repeat // 2) if big else a.vtk_repeat
        print(f"# {name}: {label}, dims {dims}, spacing {spacing}, range [{lo:.6g}, {hi:.6g}]")
        tfs = transfer_functions(lo, hi)
        vws = views(dims, spacing, origin)
        if a.quick:
            tfs = {"ramp": tfs["ramp"]}
            vws = {"front": vws["front"]}
        for tfn, tf in tfs.items():
            for vn, cam in vws.items():
                tag = f"{name}_{tfn}_{vn}"
                scene = os.path.join(vdir, f"{tag}.json")
                write_scene(scene, store, cam, tf)
                vtk_png = os.path.join(vdir, f"{tag}_vtk.png")
                vtk_ms = vtk_frame(scene, level0, vtk_png, vtk_repeat)
                cases = [(0, "mean", 0.0)]
                if not a.quick:
                    cases += [(l, d, 0.0) for l in (1, 2) for d in ("mean", "gaussian")]
                    cases += [(l, "gaussian", OPACITY_FLOOR) for l in (1, 2)]
                for level, dist, floor in cases:
                    write_scene(scene, store, cam, tf, level, dist, floor)
                    png = os.path.join(vdir, f"{tag}_l{level}_{dist}_f{floor}.png")
                    st = volstream_frame(a.cli, scene, png, os.path.join(vdir, "st.json"),
                                         a.repeat)
                    row = {"volume": name, "tf": tfn, "view": vn, "level": level,
                           "distribution": dist, "opacity_floor": floor,
                           "volstream_ms": round(st["frame_ms"], 2), "vtk_l0_ms": round(vtk_ms, 2),
                           "ratio_vs_vtk": round(vtk_ms / st["frame_ms"], 3),
                           "rmse_vs_vtk_l0": round(rmse(png, vtk_png), 4),
                           "splats": st.get("splats"), "bricks_visited": st.get("bricks_visited"),
                           "method": st.get("method", "splat")}
                    if level == 0:
                        side_by_side(png, vtk_png, os.path.join(vdir, f"{tag}_side.png"))
                    rows.append(row)
                    print(", ".join(f"{k} {v}" for k, v in row.items()), flush=True)
                if not a.quick and volstream is not None:
                    rows.append(auto_orbit(name, tfn, vn, store, cam, tf, vtk_ms))
                    r = rows[-1]
                    print(f"auto: levels {r['auto_levels']}, {100 * r['auto_within_1.25x']:.0f}% "
                          f"of {AUTO_FRAMES} orbit frames within 1.25x {AUTO_BUDGET_MS} ms; "
                          f"still: {r['auto_refine']}", flush=True)
        # A translucent isosurface with shading, beside VTK's shaded volume whose function is a
        # spike at the isovalue (outside the ratio target: not the same picture by design).
        iso = lo + 0.35 * (hi - lo)
        cam = vws["front"]
        scene = os.path.join(vdir, "iso.json")
        write_scene(scene, store, cam, tfs.get("broad", tfs["ramp"]), 0, "mean", 0.0,
                    [{"value": iso, "color": [1, 1, 1, 0.4]}])
        png = os.path.join(vdir, "iso_volstream.png")
        st = volstream_frame(a.cli, scene, png, os.path.join(vdir, "st.json"), a.repeat)
        w = 0.01 * (hi - lo)
        spike = [[lo, 0, 0, 0, 0], [iso - w, 1, 1, 1, 0], [iso, 1, 1, 1, 0.4],
                 [iso + w, 1, 1, 1, 0], [hi, 0, 0, 0, 0]]
        vscene = os.path.join(vdir, "iso_vtk.json")
        write_scene(vscene, store, cam, spike)
        vpng = os.path.join(vdir, "iso_vtk.png")
        vms = vtk_frame(vscene, level0, vpng, vtk_repeat, shade=True)
        side_by_side(png, vpng, os.path.join(vdir, "iso_side.png"))
        rows.append({"volume": name, "tf": "isosurface", "view": "front", "level": 0,
                     "distribution": "mean", "opacity_floor": 0.0,
                     "volstream_ms": round(st["frame_ms"], 2), "vtk_l0_ms": round(vms, 2),
                     "ratio_vs_vtk": round(vms / st["frame_ms"], 3),
                     "rmse_vs_vtk_l0": round(rmse(png, vpng), 4), "splats": st.get("splats"),
                     "bricks_visited": st.get("bricks_visited"),
                     "method": st.get("method", "splat")})
        print(", ".join(f"{k} {v}" for k, v in rows[-1].items()), flush=True)

    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(os.path.join(a.out, "suite.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    lines = ["| volume | tf | view | level | dist | floor | volstream ms | VTK L0 ms | ratio | "
             "RMSE vs VTK L0 |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['volume']} | {r['tf']} | {r['view']} | {r['level']} | "
                     f"{r['distribution']} | {r['opacity_floor']} | {r['volstream_ms']} | "
                     f"{r['vtk_l0_ms']} | {r['ratio_vs_vtk']} | {r['rmse_vs_vtk_l0']} |")
    l0 = [r for r in rows if r["level"] == 0 and r["tf"] != "isosurface"]
    if l0:
        ratios = [r["ratio_vs_vtk"] for r in l0]
        lines.append("")
        lines.append(f"Level 0 against VTK over {len(l0)} scenes: min {min(ratios):.2f}x, "
                     f"median {statistics.median(ratios):.2f}x, max {max(ratios):.2f}x.")
    autos = [r for r in rows if r["level"] == "auto"]
    if autos:
        allf = sum(r["auto_within_1.25x"] for r in autos) / len(autos)
        lines.append(f"Automatic level ({AUTO_BUDGET_MS:.0f} ms budget, {AUTO_FRAMES}-frame "
                     f"orbits): frames within 1.25x the budget {allf:.0%} over all scenes, worst "
                     f"scene {min(r['auto_within_1.25x'] for r in autos):.0%}.")
    lines.append(f"Load after: {open('/proc/loadavg').read()[:14]}")
    with open(os.path.join(a.out, "suite.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    t0 = time.time()
    rc = main()
    print(f"# suite took {time.time() - t0:.0f} s")
    sys.exit(rc)
