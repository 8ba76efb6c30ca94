#!/usr/bin/env bash
# Throughput of `voxsphere run` over many objects (issue #8): N phantoms of varied shapes
# (voxsphere demo --generate N, surfaces of 2k-30k vertices), run with 1 and 2 threads through
# the full default pipeline; prints objects per second and the peak RSS of each run, then the
# same for N objects of ~5k vertices with a degree-15 fit (the issue's target case).
# Usage: scripts/bench_batch.sh [N=1000] [WORK_DIR=/tmp/voxsphere_bench_batch]
# (N=1000 takes hours on a 2-core machine at the present speed; the README quotes smaller N.)
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-1000}
WORK=${2:-/tmp/voxsphere_bench_batch}
BIN=build/voxsphere
[ -x "$BIN" ] || bash scripts/setup.sh
command -v /usr/bin/time >/dev/null || { echo "bench_batch: needs /usr/bin/time (Debian package time)"; exit 1; }
echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(date -u +%F)"

bench() {  # name, generate args, extra run args
  local name=$1 gen=$2 extra=$3
  rm -rf "$WORK/$name"
  $BIN demo --quiet --generate "$N" $gen --out "$WORK/$name"
  for threads in 1 2; do
    local store="$WORK/$name/t$threads.h5"
    local stats
    stats=$( { /usr/bin/time -f "%e %M" $BIN run "$WORK/$name/generated/manifest.csv" --out "$store" \
               --overwrite --quiet --threads "$threads" $extra 2>&1 >/dev/null; } | tail -n 1 || true)
    local seconds=${stats% *} rss=${stats#* }
    local objects
    objects=$($BIN inspect "$store" --json 2>/dev/null | wc -l)
    awk -v n="$objects" -v s="$seconds" -v r="$rss" -v t="$threads" -v name="$name" \
      'BEGIN { printf "%-10s threads %d: %d objects in %.1f s = %.2f objects/s, peak RSS %.0f MiB\n", name, t, n, s, n / s, r / 1024 }'
  done
}

bench varied "--vertex-range 2000,30000" ""
bench 5k "--vertex-range 4500,5500" "--set sh.error_degrees=[5,10,15] --set sh.degree=15"
