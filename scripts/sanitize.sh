#!/usr/bin/env bash
# Builds and runs the test suite under sanitizers:
#   asan: every suite under AddressSanitizer + UndefinedBehaviorSanitizer (build-asan)
#   tsan: the async loader / cache / stress tests and the DTHT (prefetch) tests under
#         ThreadSanitizer (build-tsan)
# Usage: scripts/sanitize.sh asan|tsan [extra ctest args...]
# Env: VOLSTREAM_SANITIZE_BUILD_DIR overrides the build dir; SANITIZE_FRESH=1 starts from scratch;
#      CC/CXX pick the compiler (default: the system one, as in CI).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
mode="${1:-}"
shift || true
supp="$root/tests/sanitizers"

case "$mode" in
  asan)
    build="${VOLSTREAM_SANITIZE_BUILD_DIR:-$root/build-asan}"
    sanitize="address,undefined"
    targets=()  # everything
    ;;
  tsan)
    build="${VOLSTREAM_SANITIZE_BUILD_DIR:-$root/build-tsan}"
    sanitize="thread"
    targets=(async_tests dtht_tests)
    ;;
  *)
    echo "usage: $0 asan|tsan [ctest args...]" >&2
    exit 2
    ;;
esac

[[ "${SANITIZE_FRESH:-0}" == 1 ]] && rm -rf "$build"
command -v ninja > /dev/null && gen=(-G Ninja) || gen=()
# -Og -g1, not RelWithDebInfo's -O2 -g: with ASan + UBSan instrumentation GCC 12 took 109 s for
# renderer_test.cpp at -O2 -g and 19 s at -Og -g1 (same file, same run), and the sanitizer builds
# were two thirds of CI's time. -g1 keeps the line tables the reports' stacks need; NDEBUG stays
# so the tested code is the code users build.
flags="-Og -g1 -DNDEBUG"
if [[ ! -f "$build/CMakeCache.txt" ]]; then
  cmake -S "$root" -B "$build" "${gen[@]}" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="$flags" -DCMAKE_C_FLAGS_RELWITHDEBINFO="$flags" \
    -DVOLSTREAM_SANITIZE="$sanitize" -DVOLSTREAM_BUILD_TESTS=ON -DVOLSTREAM_BUILD_BENCH=OFF \
    -DVOLSTREAM_BUILD_APPS=ON
fi
cmake --build "$build" ${targets:+--target "${targets[@]}"}

# Reports fail the test (halt_on_error) with stacks; suppressions cover only PoCL/LLVM (see files).
# intercept_tls_get_addr=0: GCC 12's runtime (up to GCC 13 / LLVM 16) takes a dynamic TLS block
# whose start lands 16 bytes past a page boundary for a pre-2.25 glibc header and reads the two
# words before it as a block address and size; with dlopen'ed PoCL and image-module TLS that
# happens now and then, and LeakSanitizer's tracer dies at exit ("Tracer caught signal 11",
# exit 1, no leak reported): CI failed that way once. Static TLS and every stack are still scanned.
export ASAN_OPTIONS="intercept_tls_get_addr=0:detect_leaks=1:abort_on_error=0:halt_on_error=1:detect_stack_use_after_return=0:strict_string_checks=1:check_initialization_order=1"
export LSAN_OPTIONS="suppressions=$supp/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="suppressions=$supp/ubsan.supp:halt_on_error=1:print_stacktrace=1:print_summary=1"
export TSAN_OPTIONS="suppressions=$supp/tsan.supp:halt_on_error=1:second_deadlock_stack=1:history_size=4"

cd "$build"
# install_consumer links the installed (sanitized) static libraries into an unsanitized
# consumer, which cannot work: it is covered by the normal build. Under tsan only the named
# binaries are built, so the placeholders ctest adds for the others are excluded.
# The Python tests (label python) need a plain interpreter to load the extension, and a plain
# interpreter cannot load a sanitized module (the runtime must come first): the normal build
# runs them.
echo "sanitize.sh: python tests skipped under sanitizers (a plain interpreter cannot load sanitized modules)"
ctest --output-on-failure -j2 --timeout 1800 -LE 'install|python' -E '_NOT_BUILT$' "$@"
