#!/usr/bin/env bash
# A DTHT step whose tiles are mostly reused (issue 5): a static scan with a local, moving change —
# bonsai_ct (256^3) plus a contrast blob (a Gaussian of radius ~10 voxels, 40% of the range) that
# moves 6 voxels per step across the volume, as a bolus moves through a static CT. Builds the DTHT
# store of the series, plays it with `volstream render --steps` (differential active-set updates,
# tiles of untouched bricks reused) and renders the last step fresh (`--cold`) for comparison.
#
# Usage: bench/dtht_local_reuse.sh [BUILD_DIR] [OUT_DIR] [STEPS]
#   Uses ../shared/data/bonsai_ct when present, else a generated 256^3 plume volume.
#   Needs Debian's python3-numpy (/usr/bin/python3).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:-$here/../build}"
out="${2:-/tmp/volstream-dtht-reuse}"
steps="${3:-12}"
vs="$build/apps/volstream"
mkdir -p "$out/series"
vol="$here/../../shared/data/bonsai_ct/bonsai.nii.gz"
if [[ ! -f "$vol" ]]; then
  "$vs" generate plumes -o "$out/gen" --dims 256,256,256 --steps 1 >/dev/null
  vol="$out/gen/plume_000.nrrd"
fi
echo "# machine: $(nproc) cores, $(uname -r); load before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# base volume: $vol; $steps steps"
# Level 0 of a HYBON store is the input as float32: the simplest way to a raw NRRD numpy reads.
"$vs" hybon build "$vol" -o "$out/base.hybon" >/dev/null
"$vs" hybon extract "$out/base.hybon" --level 0 -o "$out/base" >/dev/null
/usr/bin/python3 - "$out" "$steps" "$here" <<'PY'
import sys
import numpy as np
out, steps, here = sys.argv[1], int(sys.argv[2]), sys.argv[3]
sys.path.insert(0, here)
import nrrd_raw
base = np.nan_to_num(nrrd_raw.read(out + "/base_mu.nrrd"))
lo, hi = float(base.min()), float(base.max())
z, y, x = np.indices(base.shape, dtype=np.float32)
for t in range(steps):
    # The blob travels along x through the middle of the volume.
    cx, cy, cz = 40.0 + 6.0 * t, base.shape[1] / 2, base.shape[0] / 2
    blob = np.exp(-((x - cx) ** 2 + (y - cy) ** 2 + (z - cz) ** 2) / (2 * 10.0 ** 2))
    nrrd_raw.write("%s/series/step_%03d.nrrd" % (out, t), base + 0.4 * (hi - lo) * blob)
print("# value range %.3g .. %.3g" % (lo, hi))
PY
"$vs" dtht build "$out/series" -o "$out/s.dtht" --lambda 0.01 --bins 100 | tail -1
range=$("$vs" info "$out/s.dtht" | sed -n 's/.* bins over \[\([^,]*\), \([^]]*\)\].*/\1 \2/p' | head -1)
lo=${range% *}; hi=${range#* }
read -r a b c < <(/usr/bin/python3 -c "
lo, hi = float('$lo'), float('$hi'); r = hi - lo
print(lo + 0.15 * r, lo + 0.5 * r, hi)")
scene() {  # scene FILE TIME
  cat > "$1" <<JSON
{"data": {"dtht": "$out/s.dtht", "time": $2, "range": [$a, $hi]},
 "image": {"width": 512, "height": 512, "background": [0, 0, 0, 1]},
 "transfer_function": {"points": [[$a, 0.2, 0.6, 0.2, 0], [$b, 0.9, 0.7, 0.3, 0.1], [$c, 1, 0.3, 0.2, 0.5]]}}
JSON
}
scene "$out/play.json" 0
"$vs" render "$out/play.json" -o "$out/play.png" --steps "0:$((steps - 1))" | tee "$out/steps.txt" |
  sed 's/ -> .*//'
scene "$out/fresh.json" $((steps - 1))
"$vs" render "$out/fresh.json" -o "$out/fresh.png" --repeat 3 --cold --compare \
  "$out/play_t$(printf %04d $((steps - 1))).png" | sed 's/ -> .*//'
awk '/^step/ && $2 != "0:" {n++; u += $4; f += $7; r += $9; k += $12}
     END {if (n) printf "steps 1..%d: mean update %.1f ms, mean frame %.1f ms, %.0f%% of tiles reused\n",
          n, u / n, f / n, 100 * k / (r + k)}' "$out/steps.txt"
echo "# load after: $(cut -d' ' -f1-3 /proc/loadavg)"
