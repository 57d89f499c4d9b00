#!/usr/bin/env bash
# volstream's Zarr reader against zarr-python on the same page-cached 512³ float32 store (blosc lz4
# + shuffle, 64³ chunks): writes the store once, then times both reading it whole, best of 3.
#
# usage: bench/zarr_vs_python.sh [BUILD_DIR]   (BUILD_DIR defaults to ./build, with bench built)
#   VOLSTREAM_ZARR_BENCH: where the store goes (default $TMPDIR/volstream-zarr-bench/v512.zarr)
set -euo pipefail
build=${1:-build}
bench="$build/bench/zarr_bench"
[[ -x "$bench" ]] || { echo "zarr_vs_python.sh: $bench not built (target zarr_bench)" >&2; exit 1; }
export VOLSTREAM_ZARR_BENCH=${VOLSTREAM_ZARR_BENCH:-${TMPDIR:-/tmp}/volstream-zarr-bench/v512.zarr}
store=$VOLSTREAM_ZARR_BENCH
py=/usr/bin/python3
if [[ ! -f "$store/.zarray" ]]; then
    mkdir -p "$(dirname "$store")"
    "$py" - "$store" <<'PY'
import sys, numpy as np, numcodecs, zarr
n = 512
t = np.linspace(0, 6, n, dtype=np.float32)
rng = np.random.default_rng(1)
v = np.sin(t)[None, None, :] * np.cos(t)[None, :, None] + 0.25 * t[:, None, None]
v = (v + 0.01 * rng.standard_normal((n, n, n), dtype=np.float32)).astype("<f4")
a = zarr.open_array(sys.argv[1], mode="w", shape=v.shape, chunks=(64, 64, 64), dtype="<f4",
                    compressor=numcodecs.Blosc(cname="lz4", clevel=5, shuffle=1))
a[...] = v
PY
fi
cat "$store"/* > /dev/null  # page cache
echo "store: $store ($(du -sh "$store" | cut -f1))"
"$bench" --benchmark_repetitions=3 --benchmark_report_aggregates_only=false 2>&1 | grep -E "BM_|Run on|CPU"
"$py" - "$store" <<'PY'
import sys, time, zarr
a = zarr.open_array(sys.argv[1], mode="r")
best = min((lambda t0: (a[...], time.perf_counter() - t0)[1])(time.perf_counter()) for _ in range(3))
print("zarr-python %s whole array: %.1f ms (%.0f MB/s)" % (zarr.__version__, best * 1e3,
      a.nbytes / best / 1e6))
PY
