#!/usr/bin/env bash
# The main job on the default dataset: generate the project's synthetic plume series, analyse it,
# build its DTHT and HYBON stores, play through time, and render images at several levels in mean
# and Gaussian modes, with and without a translucent isosurface. Outputs go to demo-out/ (or $1).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$root/demo-out}"
"$root/scripts/install-deps.sh"
echo "== building (first time: a few minutes)"
"$root/scripts/build.sh" -DVOLSTREAM_BUILD_TESTS=OFF -DVOLSTREAM_BUILD_BENCH=OFF
vs="${VOLSTREAM_BUILD_DIR:-$root/build}/apps/volstream"
mkdir -p "$out"
if [[ ! -f "$out/plumes/plume_047.nrrd" ]]; then
  echo "== generating the default dataset: 48 steps of 128x128x64 float32 plumes"
  "$vs" generate plumes -o "$out/plumes" --dims 128,128,64 --steps 48
fi
echo "== volstream info (one step)"
"$vs" info "$out/plumes/plume_000.nrrd"
echo
echo "== volstream info (the series)"
"$vs" info "$out/plumes"
echo
echo "== volstream analyze: temporal coherence and histograms (thesis 3.2)"
"$vs" analyze "$out/plumes" --lambda 0.003,0.01,0.03 --bins 100 --csv "$out/plumes" \
  --plot "$out/plumes_analysis.png"
echo
echo "== volstream dtht build: differential time-histogram table, lambda = 1% of the range"
"$vs" dtht build "$out/plumes" -o "$out/plumes.dtht" --lambda 0.01 --bins 100
echo
echo "== volstream dtht play: 48 steps through the bins of [0.3, 1.3], differential vs direct loading"
"$vs" dtht play "$out/plumes.dtht" --range 0.3:1.3 --mode differential --csv "$out/play_differential.csv" | tail -2
"$vs" dtht play "$out/plumes.dtht" --range 0.3:1.3 --mode direct --csv "$out/play_direct.csv" | tail -2
"$vs" dtht extract "$out/plumes.dtht" --time 47 --range 0.3:1.3 -o "$out/step47_active.nrrd"
echo
echo "== volstream hybon build: Gaussian multi-resolution octree of step 0 (tent filter)"
"$vs" hybon build "$out/plumes/plume_000.nrrd" -o "$out/plume_000.hybon" --filter tent
"$vs" hybon extract "$out/plume_000.hybon" --level 2 -o "$out/plume_000_level2"
echo
echo "== volstream render: step 0's HYBON store at levels 0-2, mean and Gaussian, with and without an isosurface"
mkdir -p "$out/render"
tf='{"points": [[0.05, 0.1, 0.2, 1.0, 0.0], [0.3, 0.2, 0.8, 0.5, 0.02], [0.6, 1.0, 0.8, 0.2, 0.08], [1.0, 1.0, 0.3, 0.1, 0.3]]}'
scene() {  # scene FILE LEVEL DIST ISOSURFACES
  cat > "$1" <<JSON
{"data": "$out/plume_000.hybon", "image": {"width": 384, "height": 384, "background": [0.02, 0.02, 0.05, 1]},
 "transfer_function": $tf, "distribution": "$3", "level": $2, "isosurfaces": $4}
JSON
}
noiso='[]'
iso='[{"value": 0.45, "color": [1.0, 1.0, 1.0, 0.35]}]'
summary="$out/render/summary.txt"
: > "$summary"
for isos in noiso iso; do
  scene "$out/render/scene.json" 0 mean "${!isos}"
  "$vs" render "$out/render/scene.json" -o "$out/render/level0_mean_$isos.png" --repeat 3 --cold | tee -a "$summary"
  for l in 1 2; do
    for d in mean gaussian; do
      scene "$out/render/scene.json" $l $d "${!isos}"
      "$vs" render "$out/render/scene.json" -o "$out/render/level${l}_${d}_$isos.png" --repeat 3 --cold \
        --compare "$out/render/level0_mean_$isos.png" | tee -a "$summary"
    done
  done
done
echo
echo "== volstream render --steps: DTHT playback of all 48 steps (differential updates; tiles of untouched bricks reused)"
cat > "$out/render/dtht_scene.json" <<JSON
{"data": {"dtht": "$out/plumes.dtht", "time": 0, "range": [0.3, 1.3]},
 "image": {"width": 256, "height": 256, "background": [0.02, 0.02, 0.05, 1]},
 "transfer_function": {"points": [[0.3, 1.0, 0.6, 0.1, 0.05], [1.0, 1.0, 0.2, 0.1, 0.4]]}}
JSON
"$vs" render "$out/render/dtht_scene.json" -o "$out/render/dtht.png" --steps 0:47 > "$out/render/dtht_steps.txt"
tail -3 "$out/render/dtht_steps.txt"
awk '/^step/ {n++; u += $4; f += $7; r += $9; k += $12} END {if (n) printf "DTHT playback: %d steps, mean update %.1f ms, mean frame %.1f ms, %.0f%% of tiles reused\n", n, u / n, f / n, 100 * k / (r + k)}' "$out/render/dtht_steps.txt" | tee -a "$summary"
echo
echo "outputs are in $out:"
echo "  plumes/                 the generated series (48 NRRD files)"
echo "  plumes_coherence.csv, plumes_histogram.csv, plumes_analysis.png   volstream analyze"
echo "  plumes.dtht, play_*.csv, step47_active.nrrd                        DTHT store, playback costs, one extracted step"
echo "  plume_000.hybon, plume_000_level2_{mu,sigma}.nrrd                  HYBON store and its level-2 Gaussian summary"
echo "  render/level*_*.png, render/summary.txt                             renders per level and mode (frame ms, RMSE vs level 0)"
echo "  render/dtht_t*.png, render/dtht_steps.txt                           DTHT playback renders and per-step costs"
