#!/usr/bin/env bash
# Runs one libFuzzer target for a given time on its seed corpus and prints executions and findings.
# Usage: tests/fuzz/run_fuzz.sh TARGET SECONDS [libFuzzer args...]
#   TARGET: fuzz_nrrd fuzz_nifti fuzz_vti fuzz_raw fuzz_metaimage fuzz_legacy_vtk fuzz_slc fuzz_bov fuzz_hdf5 fuzz_netcdf fuzz_tiff fuzz_zarr fuzz_hybon fuzz_dtht fuzz_scene (or "all": each in turn)
# Env: VOLSTREAM_FUZZ_BUILD (default build-fuzz), VOLSTREAM_FUZZ_CORPUS (seeds from
# make_corpus.sh; new inputs go to its work/ subdirectory), VOLSTREAM_FUZZ_ARTIFACTS (crashes),
# FUZZ_MALLOC_LIMIT_MB (default 256: any single allocation above it is a finding — a hostile
# header must be refused before it allocates).
# Exit status: 0 when nothing was found, 1 on findings, 2 on usage errors.
set -uo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
target="${1:-}"
seconds="${2:-}"
if [[ -z "$target" || -z "$seconds" ]]; then
  echo "usage: $0 TARGET SECONDS [libFuzzer args...]" >&2
  exit 2
fi
shift 2
if [[ "$target" == all ]]; then
  rc=0
  for t in fuzz_nrrd fuzz_nifti fuzz_vti fuzz_raw fuzz_metaimage fuzz_legacy_vtk fuzz_slc fuzz_bov fuzz_hdf5 fuzz_netcdf fuzz_tiff fuzz_zarr fuzz_hybon fuzz_dtht fuzz_scene; do
    "$0" "$t" "$seconds" "$@" || rc=1
  done
  exit $rc
fi
build="${VOLSTREAM_FUZZ_BUILD:-$root/build-fuzz}"
corpus="${VOLSTREAM_FUZZ_CORPUS:-/tmp/volstream-fuzz-corpus}"
artifacts="${VOLSTREAM_FUZZ_ARTIFACTS:-/tmp/volstream-fuzz-artifacts}"
bin="$build/tests/fuzz/$target"
[[ -x "$bin" ]] || { echo "run_fuzz: $bin not built (ninja -C $build volstream_fuzz)" >&2; exit 2; }
seeds="$corpus/$target"
work="$corpus/work/$target"
mkdir -p "$seeds" "$work" "$artifacts"
[[ -n "$(ls -A "$seeds")" ]] || echo "run_fuzz: warning: no seeds in $seeds (run make_corpus.sh)" >&2
log="$artifacts/$target.log"
before="$(ls "$artifacts" | grep -c "^$target-" || true)"

# Leaks are findings too; UBSan reports abort so that libFuzzer keeps the input.
# intercept_tls_get_addr=0: see scripts/sanitize.sh (a GCC 12 runtime bug kills the leak tracer now and then).
export ASAN_OPTIONS="${ASAN_OPTIONS:-intercept_tls_get_addr=0:detect_leaks=1:allocator_may_return_null=0}"
export LSAN_OPTIONS="${LSAN_OPTIONS:-suppressions=$root/tests/fuzz/lsan_suppressions.txt:print_suppressions=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-halt_on_error=1:abort_on_error=1:print_stacktrace=1}"
"$bin" "$work" "$seeds" -max_total_time="$seconds" -rss_limit_mb=2048 \
  -malloc_limit_mb="${FUZZ_MALLOC_LIMIT_MB:-256}" -timeout=30 -print_final_stats=1 \
  -artifact_prefix="$artifacts/$target-" "$@" < /dev/null > "$log" 2>&1
status=$?

runs="$(awk '/stat::number_of_executed_units:/ {v = $2} END {print v}' "$log")"
rate="$(awk '/stat::average_exec_per_sec:/ {v = $2} END {print v}' "$log")"
cov="$(grep -o 'cov: [0-9]*' "$log" | tail -1 | awk '{print $2}')"
after="$(ls "$artifacts" | grep -c "^$target-" || true)"
found=$((after - before))
echo "$target: ${seconds}s, ${runs:-?} execs, ${rate:-?} exec/s, coverage ${cov:-?} edges," \
     "corpus $(ls "$work" | wc -l) inputs, $found new finding(s), libFuzzer exit $status (log $log)"
if [[ $found -gt 0 || $status -ne 0 ]]; then
  grep -E '^==[0-9]+==ERROR|SUMMARY|runtime error|malloc\(|out-of-memory|Test unit written' "$log" | head -20
  exit 1
fi
exit 0
