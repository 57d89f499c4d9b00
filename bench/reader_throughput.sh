#!/usr/bin/env bash
# Reader throughput against the floor: runs reader_bench (whole-volume slab streaming per format),
# times `cat FILE > /dev/null` on the same page-cached files, and for the compressed formats
# compares with plain zlib inflate loops (in the bench) and `zcat`. Prints one table.
#
# usage: bench/reader_throughput.sh [BUILD_DIR] [extra reader_bench flags...]
#   BUILD_DIR defaults to ./build (configure with -DVOLSTREAM_BUILD_BENCH=ON, Release).
#   VOLSTREAM_BENCH_DIR / VOLSTREAM_BENCH_NZ choose where the files go and the volume's z size.
set -euo pipefail

build=${1:-build}
shift || true
bench="$build/bench/reader_bench"
if [[ ! -x "$bench" ]]; then
    echo "reader_throughput.sh: $bench not found (build the reader_bench target first)" >&2
    exit 1
fi
export VOLSTREAM_BENCH_DIR=${VOLSTREAM_BENCH_DIR:-${TMPDIR:-/tmp}/volstream-reader-bench}
dir=$VOLSTREAM_BENCH_DIR
out=$(mktemp "${TMPDIR:-/tmp}/reader_bench.XXXXXX.json")
timings=$(mktemp "${TMPDIR:-/tmp}/reader_cat.XXXXXX.txt")
trap 'rm -f "$out" "$timings"' EXIT

# The bench writes the files on its first run, so it runs first; its reads also warm the cache.
"$bench" --benchmark_out="$out" --benchmark_out_format=json "$@" >&2

# Best of three wall-clock runs of a command, in milliseconds.
best_ms() {
    local best=""
    for _ in 1 2 3; do
        local t0 t1 ms
        t0=$(date +%s%N)
        "$@" > /dev/null
        t1=$(date +%s%N)
        ms=$(( (t1 - t0) / 1000 ))
        if [[ -z "$best" || $ms -lt $best ]]; then best=$ms; fi
    done
    # microseconds -> milliseconds with three decimals
    printf '%d.%03d' $((best / 1000)) $((best % 1000))
}

declare -A files=(
    [raw]=vol.raw [nrrd_raw]=vol_raw.nrrd [nrrd_gzip]=vol_gzip.nrrd [nii]=vol.nii
    [nii_gz]=vol.nii.gz [vti_raw]=vol_raw.vti [vti_zlib]=vol_zlib.vti
)
for name in "${!files[@]}"; do
    f="$dir/${files[$name]}"
    echo "cat $name $(best_ms cat "$f")" >> "$timings"
done
echo "zcat nii_gz $(best_ms zcat "$dir/vol.nii.gz")" >> "$timings"

python3 - "$out" "$timings" "$dir" <<'EOF'
import json, os, sys
bench = json.load(open(sys.argv[1]))
ms = {}
for b in bench["benchmarks"]:
    name = b["name"].replace("/real_time", "")
    scale = {"ns": 1e-6, "us": 1e-3, "ms": 1.0, "s": 1e3}[b.get("time_unit", "ns")]
    ms[name] = b["real_time"] * scale
shell = {}
for line in open(sys.argv[2]):
    kind, name, t = line.split()
    shell[(kind, name)] = float(t)
files = {"raw": "vol.raw", "nrrd_raw": "vol_raw.nrrd", "nrrd_gzip": "vol_gzip.nrrd",
         "nii": "vol.nii", "nii_gz": "vol.nii.gz", "vti_raw": "vol_raw.vti",
         "vti_zlib": "vol_zlib.vti"}
ctx = bench.get("context", {})
print(f"# reader throughput, {ctx.get('num_cpus', '?')} CPUs, load {ctx.get('load_avg', '?')}")
print("# volume MB/s = decoded float32 bytes per second; ratios are times (reader / baseline);")
print("# pread = the same read as cat inside the bench (no process start-up); inflate = plain zlib")
hdr = ("format", "file MB", "reader ms", "volume MB/s", "pread ms", "cat ms", "reader/cat",
       "inflate ms", "reader/inflate", "zcat ms")
print("| " + " | ".join(hdr) + " |")
print("|" + "---|" * len(hdr))
for name, fname in files.items():
    path = os.path.join(sys.argv[3], fname)
    size = os.path.getsize(path) / 1e6
    r = ms.get("read/" + name)
    if r is None:
        continue
    raw_mb = None
    for b in bench["benchmarks"]:
        if b["name"].startswith("read/" + name + "/"):
            raw_mb = b.get("bytes_per_second", 0) / 1e6
    cat = shell.get(("cat", name))
    pr = ms.get("pread/" + name)
    inf = ms.get("inflate/" + name)
    z = shell.get(("zcat", name))
    cells = [name, f"{size:.0f}", f"{r:.1f}", f"{raw_mb:.0f}" if raw_mb else "-",
             f"{pr:.1f}" if pr else "-", f"{cat:.1f}" if cat else "-",
             f"{r / cat:.2f}" if cat else "-",
             f"{inf:.1f}" if inf else "-", f"{r / inf:.2f}" if inf else "-",
             f"{z:.1f}" if z else "-"]
    print("| " + " | ".join(cells) + " |")
EOF
