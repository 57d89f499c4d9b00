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
. "$(dirname "$0")/mpi_build_ranks.sh"
build_at_ranks "$V" dtht "$SERIES" "$work" "${EXTRA[@]}"
# Every store against the single-process one, step by step (one process reads each).
steps=$(info_key "$V" "$work/s1.dtht" time_steps)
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
