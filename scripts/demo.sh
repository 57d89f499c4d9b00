#!/usr/bin/env bash
# The main job on the default dataset: generate the project's synthetic plume series and a 256^3
# static plume volume, analyse the series, build its DTHT store and the volume's HYBON store, play
# through time, and render images at several levels in mean and Gaussian modes, with and without a
# translucent isosurface. Outputs go to demo-out/ (or $1).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$root/demo-out}"
"$root/scripts/install-deps.sh"
echo "== building (first time: a few minutes)"
build="${VOLSTREAM_BUILD_DIR:-$root/build}"
if [[ -f "$build/CMakeCache.txt" ]]; then
  # An existing build keeps its options (tests, benches); the demo needs only the command-line tool.
  cmake --build "$build" --target volstream_cli -j"$(nproc)" >/dev/null
else
  "$root/scripts/build.sh" -DVOLSTREAM_BUILD_TESTS=OFF -DVOLSTREAM_BUILD_BENCH=OFF
fi
vs="$build/apps/volstream"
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
"$vs" dtht build "$out/plumes" -o "$out/plumes.dtht" --lambda 0.01 --bins 100 | tee "$out/dtht_build.txt"
echo
echo "== volstream dtht play: 48 steps through the bins of [0.3, 1.3], differential vs direct loading"
"$vs" dtht play "$out/plumes.dtht" --range 0.3:1.3 --mode differential --csv "$out/play_differential.csv" | tail -2
"$vs" dtht play "$out/plumes.dtht" --range 0.3:1.3 --mode direct --csv "$out/play_direct.csv" | tail -2
"$vs" dtht extract "$out/plumes.dtht" --time 47 --range 0.3:1.3 -o "$out/step47_active.nrrd"
echo
if [[ ! -f "$out/volume/plume_000.nrrd" ]]; then
  echo "== generating the default static volume: one 256x256x256 float32 plume field (64 MiB)"
  "$vs" generate plumes -o "$out/volume" --dims 256,256,256 --steps 1 --seed 7
fi
echo "== volstream hybon build: Gaussian multi-resolution octree of the static volume (tent filter)"
"$vs" hybon build "$out/volume/plume_000.nrrd" -o "$out/volume.hybon" --filter tent | tee "$out/hybon_build.txt"
"$vs" hybon extract "$out/volume.hybon" --level 2 -o "$out/volume_level2"
echo
echo "== volstream render: the static volume's HYBON store at levels 0-2, mean and Gaussian, with and without an isosurface"
mkdir -p "$out/render"
tf='{"points": [[0.05, 0.1, 0.2, 1.0, 0.0], [0.3, 0.2, 0.8, 0.5, 0.02], [0.6, 1.0, 0.8, 0.2, 0.08], [1.0, 1.0, 0.3, 0.1, 0.3]]}'
scene() {  # scene FILE LEVEL DIST ISOSURFACES
  cat > "$1" <<JSON
{"data": "$out/volume.hybon", "image": {"width": 384, "height": 384, "background": [0.02, 0.02, 0.05, 1]},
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
echo "== volstream bench --quick: every accuracy-versus-cost knob on small generated data (CSV + PNG per knob)"
mkdir -p "$out/bench"
"$vs" bench --quick --out "$out/bench" > "$out/bench/summary.txt" 2>&1 || { cat "$out/bench/summary.txt"; exit 1; }
grep '^\[bench' "$out/bench/summary.txt"
echo
echo "== summary (one run on this machine; single timings are noisy)"
{
  awk '/^wrote .*DTHT|steps of .* voxels/ {for (i = 1; i <= NF; ++i) if ($(i+1) == "steps") s = $i; else if ($(i+1) == "voxels,") v = $i}
       /range scan/ {t = $1 + $5} END {printf "%-44s %.3g voxels/s (%d steps x %d voxels in %.2f s)\n", "preprocessing: DTHT build", s * v / t, s, v, t}' "$out/dtht_build.txt"
  awk '/^input/ {v = $(NF-1)} /^time/ {printf "%-44s %.3g voxels/s (%d voxels in %.2f s)\n", "preprocessing: HYBON build (tent)", $4, v, $2}' "$out/hybon_build.txt"
  for m in differential direct; do
    awk -F, -v m="$m" 'NR > 2 {n++; ms += $5; b += $2} END {printf "%-44s %.2f ms, %.1f KiB per step (%d steps)\n", "time step, " m " [0.3, 1.3]" (m == "direct" ? " from keyframe 0" : ""), ms / n, b / n / 1024, n}' "$out/play_$m.csv"
  done
  # Direct loading from a store with one keyframe (the default) rolls from step 0; the raw step is 4 MiB.
  grep '^DTHT playback' "$summary" | sed 's/^DTHT playback: /DTHT playback while rendering, 256x256      /'
  awk '/\.png:/ {f = $1; sub(/.*\//, "", f); sub(/\.png:/, "", f); iso = f ~ /_iso$/ ? " + isosurface" : ""
        lvl = $4; mode = $5; gsub(/[(),]/, "", mode); ms = $6; rmse = "-"
        for (i = 1; i <= NF; ++i) if ($i == "RMSE") rmse = $(i+1)
        printf "%-44s %7.1f ms, RMSE vs level 0 %s\n", "frame 384x384, level " lvl " " mode iso, ms, rmse}' "$summary"
  awk '$1 == "dtht_lambda" {l = l sep $2; e = e sep sprintf("%.3g", $4); sep = "/"}
       $1 == "hybon_level" && $2 > 0 && $4 == "mean" {lv = lv ms_ $2; m = m ms_ sprintf("%.3f", $6); ms_ = "/"}
       $1 == "hybon_level" && $2 > 0 && $4 == "gaussian" {g = g gs_ sprintf("%.4f", $6); gs_ = "/"}
       END {printf "%-44s %s (bound: lambda %s)\n", "DTHT max |f - c| / range, bench --quick", e, l
            printf "%-44s mean %s, Gaussian %s\n", "HYBON distribution RMSE, levels " lv, m, g}' "$out/bench/summary.txt"
} | tee "$out/summary.txt"
echo
echo "outputs are in $out:"
echo "  plumes/                 the generated series (48 NRRD files)"
echo "  plumes_coherence.csv, plumes_histogram.csv, plumes_analysis.png   volstream analyze"
echo "  plumes.dtht, play_*.csv, step47_active.nrrd                        DTHT store, playback costs, one extracted step"
echo "  volume/, volume.hybon, volume_level2_{mu,sigma}.nrrd               the 256^3 static volume, its HYBON store and level-2 Gaussian summary"
echo "  render/level*_*.png, render/summary.txt                             renders per level and mode (frame ms, RMSE vs level 0)"
echo "  render/dtht_t*.png, render/dtht_steps.txt                           DTHT playback renders and per-step costs"
echo "  bench/*.csv, bench/*.png, bench/summary.txt                         accuracy versus cost, one CSV and plot per knob"
echo "  summary.txt                                                         the table above"
