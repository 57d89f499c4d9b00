#!/bin/bash
# Distributed HYBON build (issue 19 item 1): the same volume built at 1, 2 and 4 ranks in one run,
# each a fresh store on the same disk, then every level of every store extracted by one process
# and compared byte for byte with the single-process store's. Prints per build the wall time
# (mpirun's start included above 1 rank), the store's bytes and each rank's line (its slices, the
# bytes it read of its own samples and got as halos, the bytes of its part, its slab's seconds,
# rank 0's levels above). This machine has 2 cores: 4 ranks are oversubscribed.
#
# usage: bench/hybon_mpi.sh BUILD_MPI_DIR [VOLUME] [-- extra hybon build args]
#   VOLUME: a volume file (default: a 256^3 float32 NRRD of smooth structure and noise)
set -euo pipefail
B=${1:?usage: $0 BUILD_MPI_DIR [VOLUME] [-- hybon build args]}
shift
V="$B/apps/volstream"
VOLUME=""
if [[ $# -gt 0 && "$1" != "--" ]]; then VOLUME=$1; shift; fi
[[ $# -gt 0 && "$1" == "--" ]] && shift
EXTRA=("$@")
work=$(mktemp -d "${TMPDIR:-/var/tmp}/hybon_mpi.XXXXXX")
trap 'rm -rf "$work"' EXIT
if [[ -z "$VOLUME" ]]; then
    /usr/bin/python3 - "$work/v.nrrd" <<'PY'
import sys, numpy as np
n = 256
z, y, x = np.mgrid[0:n, 0:n, 0:n].astype(np.float32)
v = np.sin(0.05 * x) * np.cos(0.04 * y + 0.03 * z)
v += 0.02 * np.random.default_rng(1).standard_normal(v.shape).astype(np.float32)
hdr = f"NRRD0004\ntype: float\ndimension: 3\nsizes: {n} {n} {n}\nencoding: raw\nendian: little\n\n"
open(sys.argv[1], "wb").write(hdr.encode() + v.astype("<f4").tobytes())
PY
    VOLUME="$work/v.nrrd"
fi
. "$(dirname "$0")/mpi_build_ranks.sh"
build_at_ranks "$V" hybon "$VOLUME" "$work" "${EXTRA[@]}"
levels=$(info_key "$V" "$work/s1.hybon" levels)
/usr/bin/python3 - "$V" "$work" "$levels" <<'PY'
import subprocess, sys
V, work, levels = sys.argv[1], sys.argv[2], int(sys.argv[3])
def data(store, level, kind):
    subprocess.run([V, "hybon", "extract", store, "--level", str(level), "-o", f"{work}/e"],
                   check=True, capture_output=True)
    b = open(f"{work}/e_{kind}.nrrd", "rb").read()
    return b[b.index(b"\n\n") + 2:]
for n in (2, 4):
    same = all(data(f"{work}/s1.hybon", l, k) == data(f"{work}/s{n}.hybon", l, k)
               for l in range(levels) for k in ("mu", "sigma"))
    print(f"ranks {n}: every level of {levels} equal to 1 rank's, bit for bit: {same}")
PY
