#!/usr/bin/env bash
# Builds everything with tests and runs them all through ctest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/install-deps.sh"
"$root/scripts/build.sh" -DVOLSTREAM_BUILD_TESTS=ON -DVOLSTREAM_BUILD_BENCH=ON
cd "${VOLSTREAM_BUILD_DIR:-$root/build}"
ctest --output-on-failure -j2 --timeout 900
