#!/usr/bin/env bash
# Sets up (Debian packages + build) and runs the tests.
#   scripts/test.sh                 the quick suite (every test not labelled slow; a few minutes)
#   scripts/test.sh --slow          the slow suite: the real-data validations of ../shared/data
#                                   (an hour or more on 2 cores; run it before committing a change
#                                   to the numerics)
#   scripts/test.sh --all           both
#   scripts/test.sh [ctest args]    ctest with these arguments, e.g. -R PipelineTest
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
case "${1:-}" in
  "") set -- -LE slow ;;
  --slow) shift; set -- -L slow "$@" ;;
  --all) shift ;;
esac
ctest --test-dir build --output-on-failure -j2 "$@"
