#!/usr/bin/env bash
# Builds the tests with AddressSanitizer + UndefinedBehaviorSanitizer in build-asan/ and runs the
# quick suite (ctest -LE slow). Usage: scripts/sanitize.sh [ctest args...]
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --no-build
cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DVOXSPHERE_SANITIZE=address,undefined -DVOXSPHERE_BUILD_BENCHMARKS=OFF
cmake --build build-asan
ctest --test-dir build-asan --output-on-failure -j2 -LE slow "$@"
