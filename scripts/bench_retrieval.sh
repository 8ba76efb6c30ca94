#!/usr/bin/env bash
# The retrieval benchmark (scripts/bench_retrieval.py): left/right partners of four atlases of
# ../shared/data and rotated + resampled copies, each descriptor's rank-1 hits in one table.
# Usage: scripts/bench_retrieval.sh [--bin VOXSPHERE] [--out DIR] [--copies N] [--threads N]
set -euo pipefail
cd "$(dirname "$0")/.."
exec /usr/bin/python3 scripts/bench_retrieval.py "$@"
