#!/usr/bin/env bash
# Retrains models/default-small.safetensors from the CMU clips in data/cmu (models/README.md):
# training shards with mirrored copies, the `small` configuration, clips 131_03 and 11_01 held out.
#
#   scripts/train_default_model.sh            # uses build/robustcap
#   ROBUSTCAP_BUILD_DIR=build-x scripts/train_default_model.sh [--resume]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${ROBUSTCAP_BUILD_DIR:-build}
work=${ROBUSTCAP_TRAIN_WORK:-$build/default-model}
epochs=${ROBUSTCAP_EPOCHS:-10}
if [[ ! -f $work/shards/shard_00000.npz ]]; then
  "$build/robustcap" dataset build data/cmu -o "$work/shards" --seed 1 --mirror --clips-per-shard 64 -q
fi
"$build/robustcap" train --data "$work/shards" --config small --holdout 131_03,11_01 \
  --threads 2 --seed 1 --batch 16 --epochs "$epochs" --work-dir "$work/train" \
  -o models/default-small.safetensors "$@"
