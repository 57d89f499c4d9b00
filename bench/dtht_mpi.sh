#!/bin/bash
# Distributed DTHT build (issue 19 item 2): the same series built at 1, 2 and 4 ranks in one run,
# each a fresh store, then every store's steps extracted by one process and compared with the
# single-process store's (max |a − b|, which may reach 2·λ·range where the fields restart).
# Prints per build the wall time, the store's bytes and each rank's line (steps, bytes read and
# written, scan and build seconds). This machine has 2 cores: 4 ranks are oversubscribed.
#
# usage: bench/dtht_mpi.sh BUILD_MPI_DIR [SERIES] [-- extra dtht build args]
#   SERIES: a series folder (default: `volstream generate plumes`, 128x128x64 x 48 steps)
set -euo pipefail
B=${1:?usage: $0 BUILD_MPI_DIR [SERIES] [-- dtht build args]}
shift
V="$B/apps/volstream"
SERIES=""
if [[ $# -gt 0 && "$1" != "--" ]]; then SERIES=$1; shift; fi
[[ $# -gt 0 && "$1" == "--" ]] && shift
EXTRA=("$@")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
if [[ -z "$SERIES" ]]; then
    "$V" generate plumes -o "$work/plumes" > /dev/null
    SERIES="$work/plumes"
fi
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
now() { date +%s.%N; }
for n in 1 2 4; do
    out="$work/s$n.dtht"
    t0=$(now)
    if [[ $n -eq 1 ]]; then
        "$V" dtht build "$SERIES" -o "$out" "${EXTRA[@]}" > "$work/log$n"
    else
        mpirun --oversubscribe -n "$n" "$V" dtht build "$SERIES" -o "$out" "${EXTRA[@]}" > "$work/log$n"
    fi
    t1=$(now)
    bytes=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['bytes']['file'])" \
            <("$V" info "$out" --json))
    awk -v n="$n" -v b="$t0" -v e="$t1" -v s="$bytes" \
        'BEGIN { printf "ranks %d: wall %.2f s (mpirun start included above 1 rank), store %.0f KiB\n", n, e - b, s / 1024 }'
    grep "rank " "$work/log$n" || true
done
# Every store against the single-process one, step by step (one process reads each).
steps=$(/usr/bin/python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['time_steps'])" <("$V" info "$work/s1.dtht" --json))
/usr/bin/python3 - "$V" "$work" "$steps" <<'PY'
import subprocess, sys, numpy as np
V, work, steps = sys.argv[1], sys.argv[2], int(sys.argv[3])
def extract(store, t):
    out = f"{work}/e.nrrd"
    subprocess.run([V, "dtht", "extract", store, "--time", str(t), "-o", out], check=True,
                   capture_output=True)
    data = open(out, "rb").read()
    return np.frombuffer(data[data.index(b"\n\n") + 2:], dtype="<f4")
for n in (2, 4):
    worst = 0.0
    for t in range(steps):
        a, b = extract(f"{work}/s1.dtht", t), extract(f"{work}/s{n}.dtht", t)
        m = np.isfinite(a) & np.isfinite(b)
        worst = max(worst, float(np.max(np.abs(a[m] - b[m]))) if m.any() else 0.0)
    print(f"ranks {n}: max |c(1 rank) - c({n} ranks)| over {steps} steps = {worst:.6g}")
PY
