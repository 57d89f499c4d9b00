#!/bin/bash
# HYBON build throughput against a numpy 2x2x2 mean pyramid and against copy bandwidth, side by
# side on one input (input voxels per second; the ratios are what to compare across machines).
# Usage: bench/hybon_vs_numpy.sh [BUILD_DIR] [SIZE] [DIR]   (defaults: build, 512, /tmp)
# Needs hybon_bench (configure with -DVOLSTREAM_BUILD_BENCH=ON) and python3-numpy.
set -euo pipefail
build=${1:-build}
size=${2:-512}
dir=${3:-/tmp}
here=$(cd "$(dirname "$0")" && pwd)
bench="$build/bench/hybon_bench"
[ -x "$bench" ] || { echo "hybon_vs_numpy: $bench not built (-DVOLSTREAM_BUILD_BENCH=ON)" >&2; exit 1; }
py=/usr/bin/python3
[ -x "$py" ] || py=python3
raw="$dir/hybon_bench_$size.raw"
json=$(mktemp)
trap 'rm -f "$json"' EXIT

# hybon_bench writes the input (the same generator every run) and leaves it in page cache.
"$bench" --size="$size" --dir="$dir" --benchmark_min_time=1 --benchmark_format=json \
    --benchmark_out="$json" --benchmark_out_format=json >/dev/null
cat "$raw" >/dev/null  # warm the page cache for numpy too
np=$("$py" "$here/numpy_pyramid.py" "$raw" "$size" "$size" "$size")
echo "$np"
np_rate=$(echo "$np" | sed -E 's/.* ([0-9.e+]+) input voxels\/s/\1/')
"$py" - "$json" "$np_rate" <<'PY'
import json, sys
runs = json.load(open(sys.argv[1]))["benchmarks"]
numpy_rate = float(sys.argv[2])
copy = next(r for r in runs if r["name"].startswith("BM_Memcpy"))
copy_rate = copy["items_per_second"]  # float32 voxels copied per second
print(f"copy bandwidth: {copy['bytes_per_second'] / 1e9:.2f} GB/s ({copy_rate:.3g} voxels/s)")
print(f"{'filter':8} {'voxels/s':>12} {'x numpy':>9} {'x copy':>8}")
for r in runs:
    if not r["name"].startswith("BM_HybonBuild"):
        continue
    rate = r["items_per_second"]
    name = r.get("label", r["name"]).split(",")[0]
    print(f"{name:8} {rate:12.3g} {rate / numpy_rate:9.2f} {rate / copy_rate:8.3f}")
PY
