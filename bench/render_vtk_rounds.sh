#!/usr/bin/env bash
# Level 0 against VTK, round by round (issue 5): each round renders the level-0 scene that
# bench/render_bench.sh leaves in OUT_DIR with PoCL's workers pinned (the tool's default), then
# unpinned (POCL_AFFINITY=0), then with VTK's vtkFixedPointVolumeRayCastMapper (2 threads) on the
# same float32 volume, camera, image and transfer function. Prints per round the median /
# fastest / slowest of the frames after the first, and VTK's frame rate over ours.
#
# Usage: bench/render_vtk_rounds.sh [BUILD_DIR] [OUT_DIR] [ROUNDS]
#   OUT_DIR must hold s.json, st0.json and level0_mu.nrrd from a render_bench.sh run.
#   Needs Debian's python3-vtk9 and xvfb. REPEAT (default 9) frames per render.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:-$here/../build}"
out="${2:-/tmp/volstream-render-bench}"
rounds="${3:-5}"
repeat="${REPEAT:-9}"
vs="$build/apps/volstream"
for f in s.json st0.json level0_mu.nrrd; do
  [[ -f "$out/$f" ]] || { echo "render_vtk_rounds: $out/$f missing (run render_bench.sh)" >&2; exit 1; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
echo "# machine: $(nproc) cores; round, load, pinned / unpinned / VTK ms (median/fastest/slowest), VTK/pinned"
for r in $(seq 1 "$rounds"); do
  load=$(cut -d' ' -f1 /proc/loadavg)
  "$vs" render "$out/s.json" -o "$tmp/p.png" --stats "$tmp/p.json" --repeat "$repeat" --cold >/dev/null
  POCL_AFFINITY=0 "$vs" render "$out/s.json" -o "$tmp/u.png" --stats "$tmp/u.json" \
    --repeat "$repeat" --cold >/dev/null
  vtk=$(xvfb-run -a /usr/bin/python3 "$here/vtk_raycast.py" "$out/s.json" "$out/level0_mu.nrrd" \
        --camera-from "$out/st0.json" --repeat "$repeat" 2>/dev/null | tail -1)
  /usr/bin/python3 - "$r" "$load" "$vtk" "$tmp" <<'PY'
import json, sys
r, load, vtk, tmp = sys.argv[1], sys.argv[2], sys.argv[3].split(","), sys.argv[4]
def spread(name):
    e = sorted(json.load(open(f"{tmp}/{name}.json"))["frame_ms_each"][1:])
    return e[len(e) // 2], e[0], e[-1]
p, u = spread("p"), spread("u")
vm, vf = float(vtk[0]), float(vtk[1])
print(f"{r} load {load}: pinned {p[0]:.1f}/{p[1]:.1f}/{p[2]:.1f} unpinned {u[0]:.1f}/{u[1]:.1f}/"
      f"{u[2]:.1f} VTK {vm:.1f}/{vf:.1f}; VTK/pinned median {vm / p[0]:.2f}, fastest {vf / p[1]:.2f}"
      f", VTK/unpinned median {vm / u[0]:.2f}")
PY
done
