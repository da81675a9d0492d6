#!/usr/bin/env bash
# Sets up (scripts/setup.sh) and runs every test with CTest, then the library's suites again under
# AddressSanitizer and UndefinedBehaviorSanitizer (scripts/sanitize.sh, a second build in
# ./build-asan; ROBUSTCAP_SANITIZE=0 skips it). Exit code is non-zero when any test fails.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
build_dir=${ROBUSTCAP_BUILD_DIR:-build}
ctest --test-dir "$build_dir" --output-on-failure -j "$(nproc)" "$@"
if [[ ${ROBUSTCAP_SANITIZE:-1} != 0 ]]; then
  scripts/sanitize.sh
fi
