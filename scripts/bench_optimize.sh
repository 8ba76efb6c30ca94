#!/usr/bin/env bash
# Optimizer benchmark (issue #3): every case of build/benchmarks/optimize_bench in its own
# process (so the peak-memory figure is the optimizer's own), then the exponent b of
# time ≈ c·V^b fitted per shape and thread count; then the 8 ~5k-vertex objects of issue #8
# (BM_optimize_small: default config, one thread). Usage: scripts/bench_optimize.sh [filter]
set -euo pipefail
cd "$(dirname "$0")/.."
[[ -n "${BENCH_NO_SETUP:-}" ]] || bash scripts/setup.sh > /dev/null
filter=${1:-.}
out=$(mktemp)
echo "machine: $(nproc) cores, $(lscpu | sed -n 's/^Model name: *//p'), load: $(cut -d' ' -f1-3 /proc/loadavg)"
cases=()
for shape in 0 1; do
  for v in 10000 50000 100000 200000; do
    for t in 1 2; do cases+=("BM_optimize/$shape/$v/$t/iterations:1"); done
  done
done
cases+=("BM_optimize/2/100000/1/iterations:1" "BM_optimize/2/100000/2/iterations:1")
for name in "${cases[@]}"; do
  [[ "$name" =~ $filter ]] || continue
  build/benchmarks/optimize_bench --benchmark_filter="^${name}\$" --benchmark_format=csv \
    2>/dev/null | sed -n '/^name,/p;/^"BM_optimize/p' >> "$out"
done
/usr/bin/python3 - "$out" <<'PY'
import csv, math, sys, collections
groups = collections.defaultdict(list)
hdr = None
print(f'{"case":<32}{"vertices":>9}{"seconds":>9}{"cpu s":>8}{"iters":>7}{"evals":>7}{"D_A0":>7}{"D_A":>7}{"flips":>6}{"B/vertex":>9}  stopped')
for r in csv.reader(open(sys.argv[1])):
    if r[0] == "name": hdr = r; continue
    c = dict(zip(hdr, r))
    label, _, why = c["label"].partition(" | ")
    f = lambda k: float(c[k])
    secs = f("real_time")
    print(f'{label:<32}{f("vertices"):>9.0f}{secs:>9.2f}{f("cpu_time"):>8.2f}{f("iterations"):>7.0f}{f("evaluations"):>7.0f}{f("D_A_before"):>7.3f}{f("D_A"):>7.3f}{f("flips"):>6.0f}{f("bytes_per_vertex"):>9.0f}  {why}')
    groups[label].append((f("vertices"), secs))
for label, pts in groups.items():
    if len(pts) < 2: continue
    xs = [math.log(v) for v, _ in pts]; ys = [math.log(s) for _, s in pts]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)
    print(f"{label}: time ~ V^{b:.2f}")
PY
rm -f "$out"
if [[ "BM_optimize_small" =~ $filter ]]; then
  build/benchmarks/optimize_bench --benchmark_filter='^BM_optimize_small' 2>/dev/null | grep '^BM_'
fi
