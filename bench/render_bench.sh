#!/usr/bin/env bash
# Renderer benchmark (issue 5): ms per 512x512 frame of a 256^3 volume at levels 0-3, mean vs
# Gaussian, with and without an isosurface; the share of bricks a narrow transfer function skips;
# and VTK's CPU ray caster (2 threads) on the same volume, camera, image size and transfer
# function, timed in the same run; and the opacity floor (levels 1-3, Gaussian, broad function):
# frame time against the image's RMSE (8-bit PNG, all four channels) to the exact Gaussian image
# and to level 0's. DTHT steps whose tiles are mostly reused: dtht_local_reuse.sh.
#
# Usage: bench/render_bench.sh [BUILD_DIR] [OUT_DIR] [VOLUME]
#   VOLUME defaults to ../shared/data/bonsai_ct/bonsai.nii.gz when present, else a generated
#   256^3 plume volume. Needs Debian's python3-vtk9 and xvfb for the VTK side (skipped otherwise).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:-$here/../build}"
out="${2:-/tmp/volstream-render-bench}"
vol="${3:-}"
vs="$build/apps/volstream"
repeat="${REPEAT:-5}"
mkdir -p "$out"
if [[ -z "$vol" ]]; then
  if [[ -f "$here/../../shared/data/bonsai_ct/bonsai.nii.gz" ]]; then
    vol="$here/../../shared/data/bonsai_ct/bonsai.nii.gz"
  else
    "$vs" generate plumes -o "$out/gen" --dims 256,256,256 --steps 1 >/dev/null
    vol="$out/gen/plume_000.nrrd"
  fi
fi
echo "# machine: $(nproc) cores, $(uname -r); load before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# volume: $vol"
"$vs" hybon build "$vol" -o "$out/v.hybon" >/dev/null
range=$("$vs" info "$out/v.hybon" | awk '/^range/ {gsub(/[\[\],;]/, " "); print $2, $3; exit}')
lo=${range% *}; hi=${range#* }
# A broad transfer function (most of the range visible) and a narrow one (a 5% band).
read -r p1 p2 p3 p4 n1 n2 n3 < <(/usr/bin/python3 -c "
lo, hi = float('$lo'), float('$hi'); r = hi - lo
print(lo + 0.12 * r, lo + 0.25 * r, lo + 0.5 * r, hi, lo + 0.45 * r, lo + 0.475 * r, lo + 0.5 * r)")
iso=$(/usr/bin/python3 -c "print(float('$lo') + 0.35 * (float('$hi') - float('$lo')))")
scene() {  # scene FILE LEVEL DIST ISO(0/1) TF(broad/narrow) [OPACITY_FLOOR]
  local tf
  if [[ "$5" == broad ]]; then
    tf="[[$lo, 0, 0, 0, 0], [$p1, 0.2, 0.6, 0.1, 0], [$p2, 0.3, 0.8, 0.2, 0.05], [$p3, 0.9, 0.7, 0.3, 0.2], [$p4, 1, 1, 1, 0.5]]"
  else
    tf="[[$n1, 1, 0.5, 0, 0], [$n2, 1, 0.5, 0, 0.4], [$n3, 1, 0.5, 0, 0]]"
  fi
  local isos='[]'
  [[ "$4" == 1 ]] && isos="[{\"value\": $iso, \"color\": [1, 1, 1, 0.4]}]"
  cat > "$1" <<JSON
{"data": "$out/v.hybon", "image": {"width": 512, "height": 512, "background": [0, 0, 0, 1]},
 "transfer_function": {"points": $tf}, "distribution": "$3", "level": $2, "isosurfaces": $isos,
 "opacity_floor": ${6:-0}}
JSON
}
csv="$out/render_bench.csv"
echo "what,level,distribution,iso,tf,frame_ms,splat_ms,bricks_visited,bricks_skipped,bricks_total,splats,opacity_floor,rmse_vs_exact,rmse_vs_level0" > "$csv"
for tfk in broad narrow; do
  for l in 0 1 2 3; do
    for d in mean gaussian; do
      for i in 0 1; do
        [[ "$tfk" == narrow && "$i" == 1 ]] && continue
        scene "$out/s.json" "$l" "$d" "$i" "$tfk"
        "$vs" render "$out/s.json" -o "$out/l${l}_${d}_iso${i}_$tfk.png" --stats "$out/st.json" \
          --repeat "$repeat" --cold >/dev/null
        /usr/bin/python3 -c "
import json; s = json.load(open('$out/st.json'))
splat = sum(v for k, v in s['pass_ms'].items() if k.startswith('splat'))
print('volstream,$l,$d,$i,$tfk,%.1f,%.1f,%d,%d,%d,%d,0,,' % (s['frame_ms'], splat, s['bricks_visited'],
      s['bricks_skipped'], s['bricks_total'], s['splats']))" >> "$csv"
      done
    done
  done
done
# The opacity floor: Gaussian levels 1-3 at a few floors, images against the exact Gaussian
# image of the same level (floor 0, drawn above) and against level 0.
for l in 1 2 3; do
  for fl in 0.001 0.002 0.004; do
    scene "$out/s.json" "$l" gaussian 0 broad "$fl"
    img="$out/l${l}_gaussian_floor$fl.png"
    "$vs" render "$out/s.json" -o "$img" --stats "$out/st.json" --repeat "$repeat" --cold >/dev/null
    /usr/bin/python3 -c "
import json
import matplotlib.image as mi, numpy as np
s = json.load(open('$out/st.json'))
splat = sum(v for k, v in s['pass_ms'].items() if k.startswith('splat'))
a = mi.imread('$img').astype(float)
rmse = lambda f: np.sqrt(((a - mi.imread(f).astype(float)) ** 2).mean())
print('volstream,$l,gaussian,0,broad,%.1f,%.1f,%d,%d,%d,%d,$fl,%.4f,%.4f' % (s['frame_ms'], splat,
      s['bricks_visited'], s['bricks_skipped'], s['bricks_total'], s['splats'],
      rmse('$out/l${l}_gaussian_iso0_broad.png'), rmse('$out/l0_mean_iso0_broad.png')))" >> "$csv"
  done
done
# VTK on the same volume (level 0 as float32), the broad function, the camera volstream drew with.
if /usr/bin/python3 -c "import vtk" 2>/dev/null && command -v xvfb-run >/dev/null; then
  scene "$out/s.json" 0 mean 0 broad
  "$vs" render "$out/s.json" -o "$out/l0_ref.png" --stats "$out/st0.json" >/dev/null
  "$vs" hybon extract "$out/v.hybon" --level 0 -o "$out/level0" >/dev/null
  v=$(xvfb-run -a /usr/bin/python3 "$here/vtk_raycast.py" "$out/s.json" "$out/level0_mu.nrrd" \
      --camera-from "$out/st0.json" --repeat "$repeat" --png "$out/vtk.png" 2>/dev/null | tail -1)
  echo "vtk,0,mean,0,broad,${v%%,*},,,,,,,," >> "$csv"
else
  echo "# VTK skipped: apt install python3-vtk9 xvfb" >&2
fi
echo "# load after: $(cut -d' ' -f1-3 /proc/loadavg)"
column -s, -t < "$csv"
echo "# CSV: $csv; images: $out/*.png"
