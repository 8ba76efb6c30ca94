#!/usr/bin/env bash
# Sets up (Debian packages + build) and runs the whole test suite.
# Usage: scripts/test.sh [ctest args...]   e.g. scripts/test.sh -LE slow  (the quick suite)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
ctest --test-dir build --output-on-failure -j2 "$@"
