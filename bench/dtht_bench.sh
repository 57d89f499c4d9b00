#!/usr/bin/env bash
# Runs the DTHT scenario benchmark (storage share, list/array crossover, direct vs differential
# play, incremental range changes) on ../shared/data and keeps its report:
#   bench/dtht_bench.sh [BUILD_DIR] [OUT_TXT] [dtht_bench options, e.g. --scale --scale-steps=20]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build}"
out="${2:-$root/build/dtht_bench.txt}"
shift $(($# < 2 ? $# : 2))
cmake -S "$root" -B "$build" -G Ninja -DVOLSTREAM_BUILD_BENCH=ON >/dev/null
ninja -C "$build" dtht_bench
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
"$build/bench/dtht_bench" "${VOLSTREAM_DATA_DIR:-$root/../shared/data}" "$scratch" "$@" | tee "$out"
