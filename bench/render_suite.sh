#!/usr/bin/env bash
# The renderer's scene suite (issue 15), volstream against VTK's ray caster in the same run:
# see bench/render_suite.py for the volumes, transfer functions, views and what is timed.
# Usage: bench/render_suite.sh [BUILD_DIR] [OUT_DIR] [render_suite.py options...]
# Needs Debian's python3-vtk9, python3-matplotlib and xvfb (VTK renders into a virtual display).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build="${1:-$here/../build}"
out="${2:-/tmp/volstream-render-suite}"
shift $(( $# > 2 ? 2 : $# ))
if ! /usr/bin/python3 -c "import vtk, matplotlib" 2>/dev/null || ! command -v xvfb-run >/dev/null; then
  echo "render_suite: needs python3-vtk9, python3-matplotlib and xvfb (apt install them)" >&2
  exit 2
fi
exec xvfb-run -a /usr/bin/python3 "$here/render_suite.py" --cli "$build/apps/volstream" --out "$out" "$@"
