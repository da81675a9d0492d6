#!/usr/bin/env bash
# Sets up (scripts/setup.sh) and runs every test with CTest. Exit code is non-zero when any test fails.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
build_dir=${ROBUSTCAP_BUILD_DIR:-build}
ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)" "$@"
