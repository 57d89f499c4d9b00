#!/usr/bin/env bash
# volstream's TIFF stack reader against tifffile on the same page-cached files: a 256³ uint16
# multi-page TIFF (uncompressed and deflate) and a folder of its 256 slices, all written by
# tifffile, and (with Pillow) an LZW copy that only volstream is timed on. Times `volstream
# info` (opens, reads every voxel, min/max/mean) against a python3 process that does the same
# with tifffile + numpy, best of REPS, both in the same run, and
# prints tifffile / volstream (above 1: volstream is faster). Then, where the Python module is
# built (target volstream_python), the reads alone in one process: tifffile.imread against
# volstream.open(path).read(), best of REPS, checking that both read the same values.
#
# usage: bench/tiff_read_bench.sh [BUILD_DIR (default build)] [REPS (default 3)] [N (default 256)]
#   VOLSTREAM_TIFF_BENCH: where the fixtures go (default $TMPDIR/volstream-tiff-bench)
set -euo pipefail
build=${1:-build}
reps=${2:-3}
n=${3:-256}
cli="$build/apps/volstream"
[[ -x "$cli" ]] || { echo "tiff_read_bench.sh: $cli not built (target volstream)" >&2; exit 1; }
py=/usr/bin/python3
dir=${VOLSTREAM_TIFF_BENCH:-${TMPDIR:-/tmp}/volstream-tiff-bench}/n$n
if [[ ! -f "$dir/done" ]]; then
    mkdir -p "$dir/slices"
    "$py" - "$dir" "$n" <<'PY'
import os, sys
import numpy as np, tifffile
out, n = sys.argv[1], int(sys.argv[2])
z, y, x = np.ogrid[0:n, 0:n, 0:n]
rng = np.random.default_rng(1)
v = (np.sin(x / 20.0) * np.cos(y / 17.0) * np.sin(z / 23.0) + 1) * 20000
v = (v + rng.integers(0, 200, (n, n, n))).astype(np.uint16)
tifffile.imwrite(os.path.join(out, "plain.tif"), v, photometric="minisblack")
tifffile.imwrite(os.path.join(out, "deflate.tif"), v, photometric="minisblack", compression="zlib")
for k in range(n):
    tifffile.imwrite(os.path.join(out, "slices", "s%04d.tif" % k), v[k], photometric="minisblack")
try:  # LZW through Pillow's libtiff (tifffile writes and reads LZW only with imagecodecs)
    from PIL import Image
    pages = [Image.fromarray(p) for p in v]
    pages[0].save(os.path.join(out, "lzw.tif"), compression="tiff_lzw", save_all=True,
                  append_images=pages[1:])
except ImportError:
    pass
PY
    touch "$dir/done"
fi
cat "$dir"/*.tif "$dir"/slices/*.tif > /dev/null  # page cache
best() {  # best wall-clock seconds of $reps runs of "$@"
    local b=
    for ((i = 0; i < reps; ++i)); do
        local t0 t1
        t0=$(date +%s.%N)
        "$@" > /dev/null 2>&1
        t1=$(date +%s.%N)
        b=$(echo "$t1 - $t0" | bc -l | awk -v b="$b" '{ print (b == "" || $1 < b) ? $1 : b }')
    done
    echo "$b"
}
tifffile_read='
import sys, glob, numpy as np, tifffile
p = sys.argv[1]
a = tifffile.imread(sorted(glob.glob(p + "/*.tif")) if p.endswith("slices") else p)
print(a.shape, a.min(), a.max(), a.mean())'
echo "tifffile $("$py" -c 'import tifffile; print(tifffile.__version__)'), ${n}^3 uint16," \
     "load average $(cut -d' ' -f1-3 /proc/loadavg), $(nproc) cores, best of $reps"
printf "%-12s %12s %12s %10s\n" file "volstream s" "tifffile s" ratio
for f in plain.tif deflate.tif slices; do
    v=$(best "$cli" info "$dir/$f")
    t=$(best "$py" -c "$tifffile_read" "$dir/$f")
    printf "%-12s %12.3f %12.3f %10.2f\n" "$f" "$v" "$t" "$(echo "$t / $v" | bc -l)"
done
if [[ -f "$dir/lzw.tif" ]] && ! "$py" -c "import imagecodecs" 2> /dev/null; then
    printf "%-12s %12.3f %12s\n" lzw.tif "$(best "$cli" info "$dir/lzw.tif")" "(no imagecodecs)"
fi
if ls "$build"/python/volstream/_volstream*.so > /dev/null 2>&1; then
    "$py" - "$build/python" "$reps" "$dir" <<'PY'
import glob, sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np, tifffile, volstream
reps, d = int(sys.argv[2]), sys.argv[3]
print("in one process, reads alone (seconds, best of %d):" % reps)
print("%-12s %12s %12s %10s" % ("file", "volstream s", "tifffile s", "ratio"))
for f in ["plain.tif", "deflate.tif", "slices"]:
    p = d + "/" + f
    src = sorted(glob.glob(p + "/*.tif")) if f == "slices" else p
    bt = bv = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        a = tifffile.imread(src)
        bt = min(bt, time.perf_counter() - t0)
        t0 = time.perf_counter()
        b = volstream.open(p).read()
        bv = min(bv, time.perf_counter() - t0)
    same = np.array_equal(a, np.asarray(b).reshape(a.shape))
    print("%-12s %12.3f %12.3f %10.2f%s" % (f, bv, bt, bt / bv, "" if same else "  VALUES DIFFER"))
PY
else
    echo "(no Python module in $build/python: build target volstream_python for in-process times)"
fi
