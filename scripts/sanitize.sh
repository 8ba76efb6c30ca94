#!/usr/bin/env bash
# Sanitizer runs (issue #11).
#   scripts/sanitize.sh [ctest args...]
#       AddressSanitizer + UndefinedBehaviorSanitizer build in build-asan/, then the quick suite
#       (ctest -LE slow) without the tests labelled asan_skip (tests/CMakeLists.txt says which
#       and why). CI runs this after scripts/test.sh.
#   scripts/sanitize.sh --thread [ctest args...]
#       ThreadSanitizer build in build-tsan/ of the tests that run objects or loops in parallel:
#       the engine's run graph (tests/engine/run_graph_test) and the parallel-determinism tests
#       of the optimizer and the star-shaped path.
# Suppressions (false positives and library leaks): tests/sanitizers/*.supp.
# The runtimes' options (these suppressions, halt on a UBSan report) are compiled into each
# executable (tests/sanitizers/default_options.cpp), so they hold for a test run by hand and for
# the voxsphere process a CLI test starts; *SAN_OPTIONS in the environment override them.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --no-build
JOBS=${VOXSPHERE_JOBS:-2}
if [ "${1:-}" = "--thread" ]; then
  shift
  cmake -S . -B build-tsan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
        -DVOXSPHERE_SANITIZE=thread -DVOXSPHERE_BUILD_BENCHMARKS=OFF -DVOXSPHERE_X86_64_V3=OFF
  start=$SECONDS
  cmake --build build-tsan -j"$JOBS" --target run_graph_test optimize_test starshaped_test
  echo "sanitize: TSan build $((SECONDS - start)) s"
  start=$SECONDS
  ctest --test-dir build-tsan --output-on-failure -j"$JOBS" -LE slow \
        -R 'RunGraphTest|results_do_not_depend_on_the_thread_count|same_seed_and_threads' "$@"
  echo "sanitize: TSan tests $((SECONDS - start)) s"
  exit
fi
# The sanitizer builds keep the baseline ISA (VOXSPHERE_X86_64_V3=OFF): the same source and our
# own arithmetic rounds the same (the x86-64-v3 build does not contract; only Eigen's dense
# kernels use FMA there), and their compiler cache stays warm.
cmake -S . -B build-asan -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
      -DVOXSPHERE_SANITIZE=address,undefined -DVOXSPHERE_BUILD_BENCHMARKS=OFF \
      -DVOXSPHERE_X86_64_V3=OFF
start=$SECONDS
cmake --build build-asan -j"$JOBS"
echo "sanitize: ASan+UBSan build $((SECONDS - start)) s"
start=$SECONDS
ctest --test-dir build-asan --output-on-failure -j"$JOBS" -LE 'slow|asan_skip' "$@"
echo "sanitize: ASan+UBSan quick suite $((SECONDS - start)) s"
