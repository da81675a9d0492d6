#!/usr/bin/env bash
# Rebuilds models/default.safetensors (models/README.md) from the CMU corpus: about 2.2 hours on a
# 2-core CPU with AVX-512 BF16, resumable.
#
#   tar xJf ../shared/data/cmu-corpus/cmu-corpus.tar.xz -C build/   # once: the corpus, outside git
#   scripts/train_default_model.sh build/cmu-corpus/bvh              # shards, six networks, export
#   scripts/train_default_model.sh build/cmu-corpus/bvh --resume     # after an interruption
#
# Environment: ROBUSTCAP_BUILD_DIR (default build), ROBUSTCAP_TRAIN_WORK (default
# $ROBUSTCAP_BUILD_DIR/default-model: shards, checkpoints, logs), ROBUSTCAP_MODEL (default
# models/default.safetensors), ROBUSTCAP_THREADS (default 2). On a CUDA machine with a CUDA
# libtorch build (docs/training.md): ROBUSTCAP_DEVICE=cuda ROBUSTCAP_CONFIG=paper ROBUSTCAP_BATCH=256
# trains the paper's widths and schedules on the same data.
#
# What it does:
#   1. `robustcap dataset build` over the corpus tree, without the held-out test motions (subjects
#      02, 13 and 131 and 61_01-61_04, kept for `robustcap benchmark`): four passes per motion (the
#      first clean, three with a 0.8-1.25x time warp, real-IMU errors and detector failures on half
#      of their clips), each mirrored, 200-frame clips.
#   2. `robustcap train --config cpu` for the six networks, validated (and best-epoch-selected) on
#      seven other takes that are not trained on: 01_13, 05_13, 06_12, 07_07, 09_07, 14_07, 60_15.
#      The two camera-free contact and velocity networks train side by side, one thread each.
#   3. The export to $ROBUSTCAP_MODEL, and the per-network learning curves and logs next to it.
set -euo pipefail
script=$(realpath "$0")

# The whole run is one function, read before it starts: editing this file during a two-hour run
# cannot change what the run does.
main() {
  if [[ $# -lt 1 || $1 == -h || $1 == --help ]]; then
    awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$script"
    exit $(( $# < 1 ? 2 : 0 ))
  fi
  corpus=$1
  shift
  resume=()
  for arg in "$@"; do
    case $arg in
      --resume) resume=(--resume) ;;
      *) echo "train_default_model.sh: unknown option '$arg' (expected --resume)" >&2; exit 2 ;;
    esac
  done
  if [[ ! -d $corpus ]]; then
    echo "train_default_model.sh: $corpus: expected the unpacked corpus folder (see --help)" >&2
    exit 2
  fi
  corpus=$(realpath "$corpus")
  cd "$(dirname "$script")/.."

  build=${ROBUSTCAP_BUILD_DIR:-build}
  work=${ROBUSTCAP_TRAIN_WORK:-$build/default-model}
  model=${ROBUSTCAP_MODEL:-models/default.safetensors}
  threads=${ROBUSTCAP_THREADS:-2}
  config=${ROBUSTCAP_CONFIG:-cpu}
  device=${ROBUSTCAP_DEVICE:-cpu}
  batch=${ROBUSTCAP_BATCH:-64}
  cli="$build/robustcap"
  test_set='02_*,13_*,131_*,61_01,61_02,61_03,61_04'
  validation='01_13,05_13,06_12,07_07,09_07,14_07,60_15'
  start=$(date +%s)
  mkdir -p "$work"

  # 1. Shards (skipped when a finished build is there).
  if [[ ! -f $work/shards/.complete ]]; then
    rm -rf "$work/shards"
    "$cli" dataset build "$corpus" -o "$work/shards" --exclude "$test_set" --seed 1 --clip 200 --mirror \
      --copies 4 --speed 0.8,1.25 --imu-noise --vision-failures 0.5 --threads "$threads"
    touch "$work/shards/.complete"
  fi

  # 2. The six networks. Every call exports all the networks trained so far to its -o file.
  common=(--data "$work/shards" --config "$config" --device "$device" --holdout "$validation" --batch "$batch" --seed 1
          --work-dir "$work/train" "${resume[@]}")
  "$cli" train "${common[@]}" --threads "$threads" --nets rnn2 -o "$work/partial.safetensors"
  "$cli" train "${common[@]}" --threads "$threads" --nets rnn4 -o "$work/partial.safetensors"
  "$cli" train "${common[@]}" --threads "$threads" --nets rnn7 -o "$work/partial.safetensors"
  "$cli" train "${common[@]}" --threads "$threads" --nets rnn6 -o "$work/partial.safetensors"
  # Small networks gain little from a second thread: two at once, one thread each.
  "$cli" train "${common[@]}" --threads 1 --nets rnn3 -q -o "$work/partial-rnn3.safetensors" &
  rnn3=$!
  "$cli" train "${common[@]}" --threads 1 --nets rnn8 -o "$work/partial-rnn8.safetensors"
  wait "$rnn3"

  # 3. Export all six.
  "$cli" train --export-only --config "$config" --work-dir "$work/train" -q -o "$model"
  mkdir -p models/default-training
  for net in rnn2 rnn3 rnn4 rnn6 rnn7 rnn8; do
    cp "$work/train/$net/log.csv" "models/default-training/$net-log.csv"
    cp "$work/train/$net/curve.svg" "models/default-training/$net-curve.svg"
  done
  echo "train_default_model.sh: wrote $model in $(( ($(date +%s) - start) / 60 )) min"
}

main "$@"
