#!/usr/bin/env bash
# Checks that every C++ and OpenCL source is formatted as .clang-format says (clang-format 14,
# installed by scripts/install-deps.sh); prints the files that differ and fails on any.
# Usage: scripts/check-format.sh [--fix]   (--fix rewrites them in place)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
cf=$(command -v clang-format-14 || true)
[[ -n "$cf" ]] || { echo "check-format: clang-format-14 not found (scripts/install-deps.sh)" >&2; exit 1; }
mapfile -t files < <(git ls-files '*.cpp' '*.h' '*.cl' | grep -v '^build')
if [[ "${1:-}" == "--fix" ]]; then
  "$cf" -i "${files[@]}"
  exit 0
fi
bad=()
for f in "${files[@]}"; do
  if ! "$cf" --dry-run --Werror "$f" >/dev/null 2>&1; then bad+=("$f"); fi
done
if [[ ${#bad[@]} -gt 0 ]]; then
  echo "check-format: ${#bad[@]} of ${#files[@]} files differ from clang-format-14 (run scripts/check-format.sh --fix):" >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "check-format: ${#files[@]} files formatted"
