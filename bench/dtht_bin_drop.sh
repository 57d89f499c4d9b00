#!/usr/bin/env bash
# Bin drops before and after in one run: builds dtht_bin_drop_bench a second time against the
# ActiveSet of REV (its active_set.h/.cpp; every other file from BUILD), then runs both on one store.
# Usage: bench/dtht_bin_drop.sh [BUILD (default build)] [REV (default 8c2da42)] [ROUNDS (default 2)]
# BUILD must have been configured with -DVOLSTREAM_BUILD_BENCH=ON; dtht_bin_drop_bench is built.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="$(cd "${1:-$root/build}" && pwd)"
rev="${2:-8c2da42}"
rounds="${3:-2}"
old="$build/bin_drop_old"
mkdir -p "$old/include/volstream/dtht"
git -C "$root" show "$rev:engine/include/volstream/dtht/active_set.h" \
    >"$old/include/volstream/dtht/active_set.h"
git -C "$root" show "$rev:engine/src/dtht/active_set.cpp" >"$old/active_set.cpp"
cmake --build "$build" --target dtht_bin_drop_bench >/dev/null
inc="-I$old/include -I$root/engine/include -I$root/engine/core/include -I$root/io/include"
inc="$inc -I$root/kernels/include -I$build/kernels/include"
flags="-DCL_TARGET_OPENCL_VERSION=120 -O2 -g -DNDEBUG -std=c++20"
c++ $flags -fPIC $inc -c "$old/active_set.cpp" -o "$old/active_set.o"
c++ $flags -fPIE $inc -c "$root/bench/dtht_bin_drop_bench.cpp" -o "$old/bench.o"
# The old object comes first, so the archive's own active_set.o is never pulled in.
c++ -O2 "$old/bench.o" "$old/active_set.o" -o "$old/dtht_bin_drop_bench" \
    "$build/engine/libvolstream_engine.a" "$build/io/libvolstream_io.a" \
    -lz -lzstd -llz4 -lxxhash -ldl -lblosc -lzfp \
    "$build/engine/core/libvolstream_core.a" "$build/kernels/libvolstream_kernels.a" -lOpenCL
store="${TMPDIR:-/tmp}/dtht_bin_drop_256.dtht"
"$build/bench/dtht_bin_drop_bench" --store="$store" --only=drops --reps=1 >/dev/null  # builds it
for ((i = 1; i <= rounds; ++i)); do
    echo "== after (this tree)"
    "$build/bench/dtht_bin_drop_bench" --store="$store"
    echo "== before ($rev)"
    "$old/dtht_bin_drop_bench" --store="$store"
done
