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
echo "outputs are in $out"
