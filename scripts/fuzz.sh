#!/usr/bin/env bash
# Fuzzes every parser of untrusted bytes with libFuzzer under AddressSanitizer and
# UndefinedBehaviorSanitizer (clang, a separate build in ./build-fuzz; docs/fuzzing.md).
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]
#
# SECONDS: time per target (default 60). TARGET: packet, slimevr, npy, npz, recording, take, safetensors,
# torch_checkpoint, numpy_pickle, bvh, asf_amc (default all). Each target starts from its seeds (fuzz/CMakeLists.txt) plus what
# earlier runs found (build-fuzz/corpus/TARGET). A crash, hang, leak or sanitizer report stops that
# target, leaves the input in build-fuzz/crashes/ and makes the script exit 1 after the others ran.
# Replay one: build-fuzz/fuzz/fuzz_TARGET build-fuzz/crashes/TARGET-crash-...
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=${1:-60}
if ! [[ $seconds =~ ^[0-9]+$ ]]; then
  echo "usage: scripts/fuzz.sh [SECONDS] [TARGET...]" >&2
  exit 2
fi
shift || true
targets=("$@")
((${#targets[@]})) || targets=(packet slimevr npy npz recording take safetensors torch_checkpoint numpy_pickle bvh asf_amc)

command -v clang++ > /dev/null || { echo "fuzz: clang++ is missing (scripts/setup.sh installs it)" >&2; exit 2; }
build_dir=${ROBUSTCAP_FUZZ_BUILD_DIR:-build-fuzz}
if [[ ! -f $build_dir/build.ninja ]]; then
  CXX=clang++ cmake -S . -B "$build_dir" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DROBUSTCAP_FUZZ=ON \
    -DROBUSTCAP_BUILD_TESTS=OFF -DROBUSTCAP_BUILD_BENCH=OFF -DROBUSTCAP_BUILD_TRAIN=OFF > /dev/null
fi
cmake --build "$build_dir" -j "${ROBUSTCAP_JOBS:-$(nproc)}" --target "${targets[@]/#/fuzz_}"

mkdir -p "$build_dir/crashes"
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
failed=()
for t in "${targets[@]}"; do
  corpus=$build_dir/corpus/$t
  mkdir -p "$corpus"
  while IFS= read -r seed; do
    if [[ -d $seed ]]; then cp -n "$seed"/* "$corpus"/; elif [[ -n $seed ]]; then cp -n "$seed" "$corpus"/; fi
  done < "$build_dir/fuzz/fuzz_$t.seeds"
  echo "fuzz: $t for ${seconds} s"
  if ! "$build_dir/fuzz/fuzz_$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
         -artifact_prefix="$build_dir/crashes/$t-" "$corpus" > "$build_dir/fuzz_$t.log" 2>&1; then
    failed+=("$t")
    tail -40 "$build_dir/fuzz_$t.log"
  fi
  grep -E "^stat::number_of_executed_units|^stat::peak_rss_mb" "$build_dir/fuzz_$t.log" | sed "s/^/fuzz: $t /" || true
done
if ((${#failed[@]})); then
  echo "fuzz: FAILED: ${failed[*]} (inputs in $build_dir/crashes/, logs in $build_dir/fuzz_*.log)" >&2
  exit 1
fi
echo "fuzz: ${targets[*]}: no crash in ${seconds} s each"
