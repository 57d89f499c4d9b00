#!/bin/bash
# HYBON build throughput against a numpy 2x2x2 mean pyramid and against copy bandwidth, side by
# side on one input (input voxels per second; the ratios are what to compare across machines).
# Usage: bench/hybon_vs_numpy.sh [BUILD_DIR] [SIZE] [DIR] [REPEATS]   (defaults: build, 512, /tmp, 3)
# Each repeat runs numpy, then hybon_bench (box, tent, cubic, memcpy); the best rate of each over
# the repeats is reported (on a shared machine the best run is the least disturbed one), with the
# load average before and after.
# Needs hybon_bench (configure with -DVOLSTREAM_BUILD_BENCH=ON) and python3-numpy.
set -euo pipefail
build=${1:-build}
size=${2:-512}
dir=${3:-/tmp}
repeats=${4:-3}
here=$(cd "$(dirname "$0")" && pwd)
bench="$build/bench/hybon_bench"
[ -x "$bench" ] || { echo "hybon_vs_numpy: $bench not built (-DVOLSTREAM_BUILD_BENCH=ON)" >&2; exit 1; }
py=/usr/bin/python3
[ -x "$py" ] || py=python3
raw="$dir/hybon_bench_$size.raw"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for r in $(seq 1 "$repeats"); do
    # hybon_bench writes the input (the same generator every run) and leaves it in page cache.
    "$bench" --size="$size" --dir="$dir" --benchmark_min_time=1 --benchmark_format=json \
        --benchmark_out="$tmp/run$r.json" --benchmark_out_format=json >/dev/null
    cat "$raw" >/dev/null  # warm the page cache for numpy too
    "$py" "$here/numpy_pyramid.py" "$raw" "$size" "$size" "$size" | tee "$tmp/numpy$r.txt"
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
"$py" - "$tmp" "$repeats" <<'PY'
import json, re, sys
tmp, repeats = sys.argv[1], int(sys.argv[2])
numpy_rate = 0.0
best = {}
copy = None
for r in range(1, repeats + 1):
    text = open(f"{tmp}/numpy{r}.txt").read()
    numpy_rate = max(numpy_rate, float(re.search(r"([0-9.e+]+) input voxels/s", text).group(1)))
    for run in json.load(open(f"{tmp}/run{r}.json"))["benchmarks"]:
        if run["name"].startswith("BM_Memcpy"):
            if copy is None or run["items_per_second"] > copy["items_per_second"]:
                copy = run
        elif run["name"].startswith("BM_HybonBuild"):
            name = run.get("label", run["name"]).split(",")[0]
            best[name] = max(best.get(name, 0.0), run["items_per_second"])
copy_rate = copy["items_per_second"]  # float32 voxels copied per second
print(f"best of {repeats}: numpy {numpy_rate:.3g} input voxels/s, "
      f"copy {copy['bytes_per_second'] / 1e9:.2f} GB/s ({copy_rate:.3g} voxels/s)")
print(f"{'filter':8} {'voxels/s':>12} {'x numpy':>9} {'x copy':>8}")
for name, rate in best.items():
    print(f"{name:8} {rate:12.3g} {rate / numpy_rate:9.2f} {rate / copy_rate:8.3f}")
PY
