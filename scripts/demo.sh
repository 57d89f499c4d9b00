#!/usr/bin/env bash
# The main job on the default dataset: generate the project's synthetic plume series, then
# `volstream info` and `volstream analyze` on it. Outputs go to demo-out/ (or $1).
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
echo "outputs are in $out:"
echo "  plumes/                 the generated series (48 NRRD files)"
echo "  plumes_coherence.csv, plumes_histogram.csv, plumes_analysis.png   volstream analyze"
echo "  plumes.dtht, play_*.csv, step47_active.nrrd                        DTHT store, playback costs, one extracted step"
echo "  plume_000.hybon, plume_000_level2_{mu,sigma}.nrrd                  HYBON store and its level-2 Gaussian summary"
