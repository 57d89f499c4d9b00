# Sourced by bench/dtht_mpi.sh and bench/hybon_mpi.sh (issue 19): the build of one input at 1, 2
# and 4 ranks, each a fresh store, with the same report for both store kinds.

# info_key VOLSTREAM STORE KEY[.KEY...]: one value of `volstream info STORE --json`.
info_key() {
    "$1" info "$2" --json | /usr/bin/python3 -c '
import functools, json, sys
print(functools.reduce(lambda j, k: j[k], sys.argv[1].split("."), json.load(sys.stdin)))' "$3"
}

# build_at_ranks VOLSTREAM KIND INPUT WORK [build args...]: `volstream KIND build INPUT` into
# WORK/sN.KIND at N = 1 (no mpirun), 2 and 4 ranks (oversubscribed where cores are fewer). Prints
# per build the wall time (mpirun's start included above 1 rank), the store's bytes and each
# rank's own line of the build's output; WORK/logN keeps that output.
build_at_ranks() {
    local v=$1 kind=$2 input=$3 work=$4
    shift 4
    export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
    local n out t0 t1 bytes
    for n in 1 2 4; do
        out="$work/s$n.$kind"
        sync
        t0=$(date +%s.%N)
        if [[ $n -eq 1 ]]; then
            "$v" "$kind" build "$input" -o "$out" "$@" > "$work/log$n"
        else
            mpirun --oversubscribe -n "$n" "$v" "$kind" build "$input" -o "$out" "$@" > "$work/log$n"
        fi
        t1=$(date +%s.%N)
        bytes=$(info_key "$v" "$out" bytes.file)
        awk -v n="$n" -v b="$t0" -v e="$t1" -v s="$bytes" \
            'BEGIN { printf "ranks %d: wall %.2f s, store %.2f MiB\n", n, e - b, s / 1048576 }'
        grep "rank \|^time" "$work/log$n" || true
    done
}
