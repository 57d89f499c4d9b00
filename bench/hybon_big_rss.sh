#!/bin/bash
# Out-of-core check (issue 3, not for CI): `hybon build` of a generated 2048x2048x512 float32 input
# (8 GiB) under --memory-budget 1G; prints wall time, input voxels/s and peak RSS (/usr/bin/time -v).
# Needs ~8 GiB for the input and ~11.5 GiB for the store under DIR.
# Usage: bench/hybon_big_rss.sh [BUILD_DIR] [DIR] [X,Y,Z] [BUDGET]   (KEEP_STORE=1 keeps the store)
#        (defaults: build, /tmp, 2048,2048,512, 1G)
set -euo pipefail
build=${1:-build}
dir=${2:-/tmp}
dims=${3:-2048,2048,512}
budget=${4:-1G}
cli="$build/apps/volstream"
[ -x "$cli" ] || { echo "hybon_big_rss: $cli not built" >&2; exit 1; }
[ -x /usr/bin/time ] || { echo "hybon_big_rss: needs /usr/bin/time (Debian package time)" >&2; exit 1; }
IFS=, read -r nx ny nz <<< "$dims"
raw="$dir/hybon_big_${nx}x${ny}x${nz}.raw"
bytes=$((nx * ny * nz * 4))
if [ ! -f "$raw" ] || [ "$(stat -c %s "$raw")" -ne "$bytes" ]; then
    # Slice by slice (bounded memory): a smooth field plus noise, so bricks differ.
    /usr/bin/python3 - "$raw" "$nx" "$ny" "$nz" <<'PY'
import sys
import numpy as np
path, nx, ny, nz = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
rng = np.random.default_rng(3)
y, x = np.mgrid[0:ny, 0:nx].astype(np.float32)
with open(path, "wb") as f:
    for z in range(nz):
        s = np.sin(x / 97.0) * np.cos(y / 61.0 + z / 43.0) + 0.1 * rng.standard_normal((ny, nx))
        s.astype("<f4").tofile(f)
PY
fi
printf 'NRRD0004\ntype: float\ndimension: 3\nsizes: %s %s %s\nendian: little\nencoding: raw\ndata file: %s\n' \
    "$nx" "$ny" "$nz" "$(basename "$raw")" > "$dir/hybon_big.nhdr"
out="$dir/hybon_big.hybon"
rm -f "$out"
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
/usr/bin/time -v "$cli" hybon build "$dir/hybon_big.nhdr" -o "$out" --memory-budget "$budget" \
    2> "$dir/hybon_big.time" | grep -vE '^\s*$' || { cat "$dir/hybon_big.time" >&2; exit 1; }
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
grep -E "Maximum resident set size|Elapsed \(wall clock\)" "$dir/hybon_big.time"
rss_kb=$(sed -nE 's/.*Maximum resident set size \(kbytes\): ([0-9]+)/\1/p' "$dir/hybon_big.time")
echo "peak RSS $((rss_kb / 1024)) MiB against a budget of $budget (input $((bytes >> 20)) MiB)"
[ "${KEEP_STORE:-0}" = 1 ] || rm -f "$out"  # render_out_of_core.sh keeps it
