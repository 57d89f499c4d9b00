#!/bin/bash
# HYBON build time on a denormal-filled float32 input against a normal one of the same size (issue 3:
# at most 2x slower). Both are uniform random; the denormal one lies in [1e-42, 1e-39), all below
# FLT_MIN. Reports the best of REPEATS builds per filter (the machine may be shared).
# Usage: bench/hybon_denormals.sh [BUILD_DIR] [SIZE] [DIR] [REPEATS]   (defaults: build, 256, /tmp, 3)
set -euo pipefail
build=${1:-build}
size=${2:-256}
dir=${3:-/tmp}
repeats=${4:-3}
cli="$build/apps/volstream"
[ -x "$cli" ] || { echo "hybon_denormals: $cli not built" >&2; exit 1; }
py=/usr/bin/python3
[ -x "$py" ] || py=python3
for kind in normal denormal; do
    raw="$dir/hybon_${kind}_$size.raw"
    [ -f "$raw" ] || "$py" - "$raw" "$size" "$kind" <<'PY'
import sys
import numpy as np
path, n, kind = sys.argv[1], int(sys.argv[2]), sys.argv[3]
rng = np.random.default_rng(7)
lo, hi = (1.0, 2.0) if kind == "normal" else (1e-42, 1e-39)
v = rng.uniform(lo, hi, size=(n, n, n)).astype("<f4")
if kind == "denormal":
    assert np.all(v < np.finfo(np.float32).tiny) and np.all(v > 0)
v.tofile(path)
PY
    printf 'NRRD0004\ntype: float\ndimension: 3\nsizes: %s %s %s\nendian: little\nencoding: raw\ndata file: %s\n' \
        "$size" "$size" "$size" "$(basename "$raw")" > "$dir/hybon_${kind}_$size.nhdr"
    cat "$raw" > /dev/null
done
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
printf '%-6s %12s %12s %8s\n' filter "normal s" "denormal s" ratio
for f in box tent cubic; do
    declare -A best=()
    for r in $(seq 1 "$repeats"); do
        for kind in normal denormal; do
            out="$dir/hybon_${kind}_bench.hybon"
            t=$("$cli" hybon build "$dir/hybon_${kind}_$size.nhdr" -o "$out" --filter "$f" |
                sed -nE 's/^time +([0-9.]+) s.*/\1/p')
            rm -f "$out"
            b=${best[$kind]:-}
            if [ -z "$b" ] || awk "BEGIN{exit !($t < $b)}"; then best[$kind]=$t; fi
        done
    done
    awk -v f="$f" -v n="${best[normal]}" -v d="${best[denormal]}" \
        'BEGIN{printf "%-6s %12.3f %12.3f %8.2f\n", f, n, d, d / n}'
    unset best
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
