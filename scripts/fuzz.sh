#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/, clang + ASan/UBSan) in build-fuzz/, makes the seed corpus
# (scripts/make_fuzz_corpus.py) and runs each target for SECONDS, one after the other, on one
# core (libFuzzer without -jobs is one process, one thread). Findings (crash-*, leak-*, timeout-*) land in build-fuzz/findings/;
# the last lines of each log (libFuzzer's "Done N runs", cov:, ft:) are printed.
# Usage: scripts/fuzz.sh SECONDS [target...]   (targets: image_read_fuzz mask_topology_fuzz)
set -euo pipefail
cd "$(dirname "$0")/.."
SECONDS_EACH=${1:?usage: scripts/fuzz.sh SECONDS [target...]}
shift || true
TARGETS=("$@")
[ ${#TARGETS[@]} -gt 0 ] || TARGETS=(image_read_fuzz mask_topology_fuzz)
bash scripts/setup.sh --no-build
CC=clang-14 CXX=clang++-14 cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DVOXSPHERE_FUZZ=ON -DVOXSPHERE_SANITIZE=address,undefined -DVOXSPHERE_BUILD_TESTS=OFF \
  -DVOXSPHERE_BUILD_BENCHMARKS=OFF
cmake --build build-fuzz -j"${VOXSPHERE_JOBS:-2}" --target "${TARGETS[@]}"
/usr/bin/python3 scripts/make_fuzz_corpus.py build-fuzz/seeds
mkdir -p build-fuzz/findings
export UBSAN_OPTIONS="suppressions=$PWD/tests/sanitizers/ubsan.supp:print_stacktrace=1:halt_on_error=1"
export LSAN_OPTIONS="suppressions=$PWD/tests/sanitizers/lsan.supp"
status=0
for t in "${TARGETS[@]}"; do
  corpus=build-fuzz/corpus/$t
  mkdir -p "$corpus"
  log=build-fuzz/$t.log
  echo "fuzz: $t for ${SECONDS_EACH}s (log $log)"
  # -rss_limit_mb: a reader that allocates what a lying header asks for is a finding.
  if ! build-fuzz/fuzz/$t "$corpus" "build-fuzz/seeds/$t" -max_total_time="$SECONDS_EACH" \
       -max_len=8192 -timeout=20 -rss_limit_mb=2048 \
       -artifact_prefix=build-fuzz/findings/$t- -print_final_stats=1 >"$log" 2>&1; then
    echo "fuzz: $t FOUND SOMETHING (see $log and build-fuzz/findings/)"
    status=1
  fi
  grep -E "^#[0-9]+.*(DONE|cov:)" "$log" | tail -1 || true
  grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb|^Done [0-9]+ runs" "$log" || true
done
exit $status
