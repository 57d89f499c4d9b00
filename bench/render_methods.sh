#!/usr/bin/env bash
# Splatting against the ray marcher (issue 15, the scene's "method"), same run, same scenes: the
# bonsai CT (or INPUT) with render_suite.py's views (front, oblique, top) and transfer functions
# (ramp, broad, narrow) at levels 0 (mean) and 1 (Gaussian), 512x512; each frame the median of
# `render --repeat 5 --cold` (tiles dropped before every frame; bricks stay cached). With Debian's
# python3-vtk9 and xvfb, VTK's vtkFixedPointVolumeRayCastMapper too (bench/vtk_raycast.py: same
# camera, function, sampling and opacity unit on level 0, median of 5 frames after an untimed
# first), and the frame rate of each method as a multiple of VTK's ("x VTK").
# Usage: bench/render_methods.sh [BUILD_DIR] [OUT_DIR] [INPUT]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:-$here/../build}"
out="${2:-/tmp/volstream-render-methods}"
input="${3:-$here/../../shared/data/bonsai_ct/bonsai.nii.gz}"
cli="$build/apps/volstream"
mkdir -p "$out"
"$cli" hybon build "$input" -o "$out/v.hybon" >/dev/null
"$cli" info "$out/v.hybon" --json >"$out/info.json"
vtk=0
if /usr/bin/python3 -c "import vtk" 2>/dev/null && command -v xvfb-run >/dev/null; then
  vtk=1
  "$cli" hybon extract "$out/v.hybon" --level 0 -o "$out/level0" >/dev/null
fi
/usr/bin/python3 - "$here" "$out" <<'PY'
import importlib.util, json, sys
here, out = sys.argv[1], sys.argv[2]
spec = importlib.util.spec_from_file_location("rs", here + "/render_suite.py")
rs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(rs)
j = json.load(open(out + "/info.json"))
lo, hi = j["value_range"]
for vn, cam in rs.views(j["dims"], j["spacing"], j["origin"]).items():
    for tn, tf in rs.transfer_functions(lo, hi).items():
        for level in (0, 1):
            rs.write_scene(f"{out}/{tn}_{vn}_l{level}.json", out + "/v.hybon", cam, tf, level,
                           "gaussian" if level else "mean")
PY
printf '%-18s %6s %10s %10s %8s %10s %8s %10s %10s\n' scene level splat_ms march_ms \
  march/spl rmse vtk_ms "splat xVTK" "march xVTK"
for s in "$out"/*_l?.json; do
  name="$(basename "$s" .json)"
  for m in splat raymarch; do
    "$cli" render "$s" -o "$out/${name}_$m.png" --method "$m" --repeat 5 --cold \
      --stats "$out/${name}_$m.json" >/dev/null
  done
  rmse="$("$cli" render "$s" -o "$out/${name}_check.png" --method raymarch \
    --compare "$out/${name}_splat.png" | sed -n 's/.*RMSE \([0-9.]*\).*/\1/p')"
  vms=nan
  if [ "$vtk" = 1 ] && [ "${name: -1}" = 0 ]; then
    vms="$(xvfb-run -a /usr/bin/python3 "$here/vtk_raycast.py" "$s" "$out/level0_mu.nrrd" \
      --repeat 5 --png "$out/${name}_vtk.png" | tail -1 | cut -d, -f1)"
  fi
  /usr/bin/python3 - "$out/${name}_splat.json" "$out/${name}_raymarch.json" "$name" "$rmse" \
    "$vms" <<'PY'
import json, sys
a, b = (json.load(open(p))["frame_ms"] for p in sys.argv[1:3])
name, rmse, v = sys.argv[3], sys.argv[4], float(sys.argv[5])
print(f"{name[:-3]:<18} {name[-1]:>6} {a:10.1f} {b:10.1f} {b / a:8.2f} {rmse:>10} {v:8.1f} "
      f"{v / a:10.2f} {v / b:10.2f}")
PY
done
