#!/usr/bin/env bash
# Retrains models/default-small.safetensors from the CMU clips in data/cmu (models/README.md):
# training shards of 50-frame clips, mirrored copies, five random cameras per clip (seeds 1-5), the
# `small` configuration, clips 131_03 and 11_01 held out for validation.
#
#   scripts/train_default_model.sh            # uses build/robustcap
#   ROBUSTCAP_BUILD_DIR=build-x ROBUSTCAP_TRAIN_WORK=dir scripts/train_default_model.sh [--resume]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${ROBUSTCAP_BUILD_DIR:-build}
work=${ROBUSTCAP_TRAIN_WORK:-$build/default-model}
cli="$build/robustcap"

# Shards: one dataset build per camera seed, gathered into one folder.
if [[ ! -f $work/shards/.complete ]]; then
  rm -rf "$work/shards"
  mkdir -p "$work/shards"
  n=0
  for seed in 1 2 3 4 5; do
    "$cli" dataset build data/cmu -o "$work/seed$seed" --seed "$seed" --mirror --clip 50 -q
    for f in "$work/seed$seed"/shard_*.npz; do
      mv "$f" "$work/shards/$(printf 'shard_%05d.npz' "$n")"
      n=$((n + 1))
    done
    rm -rf "$work/seed$seed"
  done
  touch "$work/shards/.complete"
fi

common=(--data "$work/shards" --config small --holdout 131_03,11_01 --threads 2 --seed 1 --batch 16
        --work-dir "$work/train")
# The camera-free nets, then rnn4 with Adam at 1e-3 (spec §7.2's 1e-4 is for the authors' long schedule).
"$cli" train "${common[@]}" --nets rnn2,rnn3,rnn6,rnn7 --epochs 50 -o "$work/partial.safetensors" "$@"
"$cli" train "${common[@]}" --nets rnn8 --epochs 20 -o "$work/partial.safetensors" "$@"
"$cli" train "${common[@]}" --nets rnn4 --epochs 50 --lr rnn4=1e-3 -o models/default-small.safetensors "$@"
