#!/usr/bin/env bash
# Out-of-core rendering (issue 15, not for CI): the 8 GiB volume of hybon_big_rss.sh (its store,
# built if missing) rendered under a small memory budget, per level, cold and warm:
#   cold: the store evicted from the page cache (posix_fadvise DONTNEED) before the frame;
#   warm: the same frame again in a new process (the page cache holds what the last frame read;
#         the renderer's own brick cache starts empty either way).
# Reports frame time, bytes and bricks read, peak RSS, and the bytes read against the disk's
# cold read bandwidth measured in the same run (a dd of the store after eviction).
#
# Usage: bench/render_out_of_core.sh [BUILD_DIR] [DIR] [X,Y,Z] [BUDGET] [LEVELS]
#        (defaults: build, /tmp, 2048,2048,512, 256M, "4 3 2 1 0"); IMAGE=512 sets the image edge.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
build=${1:-build}
dir=${2:-/tmp}
dims=${3:-2048,2048,512}
budget=${4:-256M}
levels=${5:-4 3 2 1 0}
image=${IMAGE:-512}
vs="$build/apps/volstream"
[ -x "$vs" ] || { echo "render_out_of_core: $vs not built" >&2; exit 1; }
[ -x /usr/bin/time ] || { echo "render_out_of_core: needs /usr/bin/time" >&2; exit 1; }
store="$dir/hybon_big.hybon"
if [ ! -f "$store" ] || [ "$(cat "$dir/hybon_big.dims" 2>/dev/null)" != "$dims" ]; then
  KEEP_STORE=1 bash "$here/hybon_big_rss.sh" "$build" "$dir" "$dims" 3G >&2  # blosc staging needs ~2.1 GiB
  echo "$dims" > "$dir/hybon_big.dims"
fi
evict() {
  /usr/bin/python3 -c "
import os, sys
fd = os.open(sys.argv[1], os.O_RDONLY)
os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
os.close(fd)" "$1"
}
store_bytes=$(stat -c %s "$store")
evict "$store"
# The cold read floor: the first GiB of the store (or all of it) read after eviction.
read_bytes=$((store_bytes < (1 << 30) ? store_bytes : (1 << 30)))
t0=$(date +%s.%N)
dd if="$store" of=/dev/null bs=8M count=$((read_bytes / 8388608)) iflag=fullblock status=none
t1=$(date +%s.%N)
disk=$(/usr/bin/python3 -c "print($read_bytes / ($t1 - $t0) / 1e6)")
evict "$store"
range=$("$vs" info "$store" | awk '/^range/ {gsub(/[\[\],;]/, " "); print $2, $3; exit}')
lo=${range% *}; hi=${range#* }
read -r p1 p2 p3 < <(/usr/bin/python3 -c "
lo, hi = float('$lo'), float('$hi'); r = hi - lo
print(lo + 0.35 * r, lo + 0.6 * r, hi)")
echo "# machine: $(nproc) cores, $(free -g | awk '/Mem:/ {print $2}') GiB; load before: $(cut -d' ' -f1-3 /proc/loadavg)"
echo "# store: $store ($dims, $(/usr/bin/python3 -c "print(round($store_bytes / 2**30, 2))") GiB), budget $budget, image ${image}x${image}"
echo "# disk cold read (dd of the store's first $((read_bytes >> 20)) MiB after eviction): ${disk%.*} MB/s"
echo "| level | frame | frame ms | bytes read | bricks visited | cache misses | peak RSS | read MB/s | vs disk |"
echo "|---|---|---|---|---|---|---|---|---|"
for level in $levels; do
  cat > "$dir/ooc_scene.json" <<JSON
{"data": "$store", "image": {"width": $image, "height": $image, "background": [0, 0, 0, 1]},
 "transfer_function": {"points": [[$lo, 0, 0, 0, 0], [$p1, 0.2, 0.5, 0.9, 0.0],
                                  [$p2, 0.9, 0.6, 0.2, 0.1], [$p3, 1, 1, 1, 0.4]]},
 "distribution": "gaussian", "level": $level}
JSON
  for kind in cold warm; do
    [ "$kind" = cold ] && evict "$store"
    /usr/bin/time -v "$vs" render "$dir/ooc_scene.json" -o "$dir/ooc_$level.png" \
      --memory-budget "$budget" --stats "$dir/ooc_stats.json" > /dev/null 2> "$dir/ooc_time.txt" ||
      { cat "$dir/ooc_time.txt" >&2; exit 1; }
    rss=$(awk -F: '/Maximum resident set size/ {print $2 + 0}' "$dir/ooc_time.txt")
    /usr/bin/python3 - "$dir/ooc_stats.json" "$level" "$kind" "$rss" "$disk" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
level, kind, rss, disk = sys.argv[2], sys.argv[3], int(sys.argv[4]), float(sys.argv[5])
ms, b = s["frame_ms"], s["bytes_read"]
mbs = b / (ms / 1e3) / 1e6 if ms > 0 else 0
print(f"| {level} | {kind} | {ms:.0f} | {b / 2**20:.1f} MiB | {s['bricks_visited']} | "
      f"{s['cache']['misses']} | {rss / 1024:.0f} MiB | {mbs:.0f} | {mbs / disk:.2f} |")
PY
  done
done
echo "# load after: $(cut -d' ' -f1-3 /proc/loadavg)"
