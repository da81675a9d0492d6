#!/usr/bin/env bash
# Fits the refinement's pose prior, models/pose_prior.npz (docs/refinement.md, models/README.md),
# from the CMU corpus without the held-out test motions (the same exclusions as
# scripts/train_default_model.sh): an 8-component full-covariance Gaussian mixture over the 69
# axis-angle components of joints 1-23, poses at 15 Hz, every motion also mirrored. About 2 minutes
# on 2 cores; the same corpus gives the same file.
#
#   tar xJf ../shared/data/cmu-corpus/cmu-corpus.tar.xz -C build/   # once: the corpus, outside git
#   scripts/fit_pose_prior.sh build/cmu-corpus/bvh [OUTPUT]          # default OUTPUT: models/pose_prior.npz
set -euo pipefail
if [[ $# -lt 1 || $1 == -h || $1 == --help ]]; then
  awk 'NR > 1 && /^#/ { sub(/^# ?/, ""); print; next } NR > 1 { exit }' "$0"
  exit $(( $# < 1 ? 2 : 0 ))
fi
corpus=$1
output=${2:-models/pose_prior.npz}
cd "$(dirname "$0")/.."
[[ -d $corpus ]] || { echo "fit_pose_prior.sh: $corpus: expected the unpacked corpus folder (see --help)" >&2; exit 2; }
test_set='02_*,13_*,131_*,61_01,61_02,61_03,61_04'
"${ROBUSTCAP_BUILD_DIR:-build}/robustcap" prior fit "$corpus" -o "$output" --exclude "$test_set" --mirror \
  --components 8 --sample-hz 15 --seed 1
