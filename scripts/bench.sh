#!/usr/bin/env bash
# Runs the Google Benchmark programs (Release build) and prints medians of 3 repetitions.
# Usage: scripts/bench.sh [benchmark filter regex]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
filter=${1:-.}
for b in build/benchmarks/*_bench; do
  echo "== $(basename "$b") ($(nproc) cores, $(lscpu | sed -n 's/^Model name: *//p'))"
  "$b" --benchmark_filter="$filter" --benchmark_repetitions=3 \
       --benchmark_report_aggregates_only=true --benchmark_display_aggregates_only=true
done
