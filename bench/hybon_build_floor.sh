#!/bin/bash
# HYBON build time against the I/O floor of its own store, measured in the same run: reading the
# input once (page cache dropped first where allowed) plus writing the store's byte count with
# fdatasync, on the file system of DIR; then the same on tmpfs (/dev/shm), where the copy
# competes with compute instead of waiting for the disk.
#
# usage: bench/hybon_build_floor.sh VOLSTREAM_BINARY [DIR] [SIZE] [TYPE]
#   SIZE: the cube edge (default 512); TYPE: float32 (default) or uint8
# Prints one line per (file system, codec): build seconds, floor seconds and their ratio.
set -euo pipefail
V=${1:?usage: $0 VOLSTREAM_BINARY [DIR] [SIZE] [TYPE]}
DIR=${2:-/tmp}
N=${3:-512}
TYPE=${4:-float32}

drop_caches() { sync; echo 3 > /proc/sys/vm/drop_caches 2>/dev/null || true; }
now() { date +%s.%N; }

run_on() {
    local where=$1 fs
    fs=$(stat -f -c %T "$where")
    local in="$where/floor_in_$$.nrrd" out="$where/floor_out_$$.hybon"
    # A smooth field with noise (compresses as a simulation or scan does, not as zeros).
    /usr/bin/python3 - "$in" "$N" "$TYPE" <<'PY'
import sys
import numpy as np
path, n, typ = sys.argv[1], int(sys.argv[2]), sys.argv[3]
x = np.linspace(0, 6, n, dtype=np.float32)
with open(path, "wb") as f:
    nrrd_type = {"float32": "float", "uint8": "uchar"}[typ]
    f.write(f"NRRD0004\ntype: {nrrd_type}\ndimension: 3\nsizes: {n} {n} {n}\n"
            f"endian: little\nencoding: raw\n\n".encode())
    rng = np.random.default_rng(1)
    for z in range(n):
        s = (np.sin(x[None, :] + 0.3 * z / n) * np.cos(x[:, None])).astype(np.float32)
        s += rng.normal(0, 0.05, s.shape).astype(np.float32)
        if typ == "uint8":
            s = np.clip((s + 1.2) * 100, 0, 255).astype(np.uint8)
        f.write(s.tobytes())
PY
    local inBytes
    inBytes=$(stat -c %s "$in")
    for codec in none blosc-zstd; do
        drop_caches
        local t0 t1 t2 t3 t4
        t0=$(now)
        "$V" hybon build "$in" -o "$out" --codec "$codec" > /dev/null
        t1=$(now)
        local storeBytes
        storeBytes=$(stat -c %s "$out")
        rm -f "$out"
        # The floor: read the input once, write the store's bytes durably.
        drop_caches
        t2=$(now)
        cat "$in" > /dev/null
        t3=$(now)
        head -c "$storeBytes" /dev/zero | dd of="$out" bs=4M conv=fdatasync status=none
        t4=$(now)
        rm -f "$out"
        awk -v fs="$fs" -v c="$codec" -v b="$t0" -v e="$t1" -v r0="$t2" -v r1="$t3" -v w1="$t4" \
            -v ib="$inBytes" -v sb="$storeBytes" 'BEGIN {
                build = e - b; floor = w1 - r0;
                printf "%-8s %-10s input %6.0f MiB store %6.0f MiB  build %6.2f s  floor %6.2f s (read %.2f, write %.2f)  build/floor %.2f\n",
                       fs, c, ib / 2^20, sb / 2^20, build, floor, r1 - r0, w1 - r1, build / floor }'
    done
    rm -f "$in"
}

run_on "$DIR"
[ -d /dev/shm ] && run_on /dev/shm
