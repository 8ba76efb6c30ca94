#!/usr/bin/env bash
# Optimizer benchmark (issue #3): every case of build/benchmarks/optimize_bench in its own
# process (so the peak-memory figure is the optimizer's own), then the exponent b of
# time ≈ c·V^b fitted per shape and thread count. Usage: scripts/bench_optimize.sh [filter]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh > /dev/null
filter=${1:-.}
out=$(mktemp)
echo "machine: $(nproc) cores, $(lscpu | sed -n 's/^Model name: *//p')"
for shape in 0 1; do
  for v in 10000 50000 100000 200000; do
    for t in 1 2; do
      name="BM_optimize/$shape/$v/$t/iterations:1"
      [[ "$name" =~ $filter ]] || continue
      build/benchmarks/optimize_bench --benchmark_filter="^${name}\$" --benchmark_format=csv \
        2>/dev/null | grep '^"BM_optimize' >> "$out"
    done
  done
done
/usr/bin/python3 - "$out" <<'PY'
import csv, math, sys, collections
rows = list(csv.reader(open(sys.argv[1])))
# name,iterations,real_time,cpu_time,time_unit,bytes_per_second,items_per_second,label,
# error_occurred,error_message, then counters in the order of the header (fixed below)
hdr = ["D_A", "D_A_before", "bytes_per_vertex", "flips", "iterations", "vertices"]
groups = collections.defaultdict(list)
print(f'{"case":<24}{"vertices":>9}{"seconds":>9}{"iters":>7}{"D_A0":>7}{"D_A":>7}{"flips":>6}{"B/vertex":>9}  stopped')
for r in rows:
    label, _, why = r[7].strip('"').partition(" | ")
    c = dict(zip(hdr, map(float, r[10:16])))
    secs = float(r[2])
    print(f'{label:<24}{c["vertices"]:>9.0f}{secs:>9.2f}{c["iterations"]:>7.0f}{c["D_A_before"]:>7.3f}{c["D_A"]:>7.3f}{c["flips"]:>6.0f}{c["bytes_per_vertex"]:>9.0f}  {why}')
    groups[label].append((c["vertices"], secs))
for label, pts in groups.items():
    if len(pts) < 2: continue
    xs = [math.log(v) for v, _ in pts]; ys = [math.log(s) for _, s in pts]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
    print(f"{label}: time ~ V^{b:.2f}")
PY
rm -f "$out"
