#!/usr/bin/env bash
# The offline exports in headless Blender (docs/output-frame.md): the demo's result.bvh and
# `run --bvh` on a synthesised CMU walk (random camera: pitched, rolled and turned) import with 24
# bones at 60 fps and every frame, the lowest bone head over the take 0-0.15 m above Blender's floor
# and the first root within 1 cm of the origin horizontally; the same run's AMASS export, read back
# by `robustcap info`, stands the same way; so does a live take (`serve --record` of the walk streamed
# by `simulate`) exported by `take export`. Exits 77 (CTest's skip) when Blender is not installed.
#
#   tests/blender/exports_on_floor.sh ROBUSTCAP_CLI SOURCE_DIR
set -euo pipefail
cli=$1
source_dir=$2

if ! command -v blender > /dev/null; then
  echo "SKIP: Debian's blender is not installed (scripts/setup.sh installs it for this test)"
  exit 77
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

blender_check() {
  local log=$work/blender.log
  if ! blender -b --factory-startup --python-exit-code 1 -P "$source_dir/tests/blender/check_bvh.py" -- "$@" \
      > "$log" 2>&1; then
    grep -E "^(measured|blender check|/)|Error|Traceback" "$log" || tail -20 "$log"
    echo "FAIL: Blender's check of $1"
    exit 1
  fi
  grep -E "^(measured|blender check)" "$log"
}

# Frames of a sensor or result file: the first dimension of `name` as `robustcap info` prints it.
frames_of() {
  "$cli" info "$1" | sed -n "s/^  $2: <f4 \[\([0-9]*\),.*/\1/p"
}

# The demo's result.bvh (the bundled clip, the bundled model).
"$cli" demo -q -o "$work/demo"
blender_check "$work/demo/result.bvh" --bones 24 --fps 60 --frames "$(frames_of "$work/demo/sensors.npz" imu_ori)"

# `run --bvh` on a synthesised walk seen by a random camera (seed 5: tilted 28 degrees from level), as
# BVH and as AMASS.
"$cli" synth "$source_dir/data/cmu/02_01.bvh" -o "$work/walk.npz" --seed 5 --vision light -q
"$cli" run -q "$work/walk.npz" -o "$work/walk_result.npz" --bvh "$work/walk.bvh"
"$cli" run -q "$work/walk.npz" -o "$work/walk_result.npz" --bvh "$work/walk_amass.npz"
frames=$(frames_of "$work/walk.npz" imu_ori)
blender_check "$work/walk.bvh" --bones 24 --fps 60 --frames "$frames"

info=$("$cli" info "$work/walk_amass.npz")
echo "$info" | grep -E "^(layout|frames|fps|lowest|first_root)"
value() { echo "$info" | sed -n "s/^$1: //p"; }
python_check="import sys; l, j, r, f, n = map(float, sys.argv[1:]); sys.exit(0 if -1e-3 <= l <= 1e-3 and 0 <= j <= 0.15 and r <= 0.01 and f == 60 and n == $frames else 1)"
if ! python3 -c "$python_check" "$(value lowest_sole_m)" "$(value lowest_joint_m)" "$(value first_root_horizontal_m)" \
    "$(value fps)" "$(value frames)"; then
  echo "FAIL: $work/walk_amass.npz: expected the lowest sole at 0, the lowest joint 0-0.15 m above the floor, the first root within 0.01 m of the origin, 60 fps and $frames frames"
  exit 1
fi
echo "amass check ok"

# A live take: the walk streamed by `simulate` into `serve --record`, exported by `take export`.
"$cli" serve --udp-port 0 --http-port -1 --unity-port -1 --record "$work/take.rec" -q > "$work/serve.out" 2>&1 &
serve_pid=$!
for _ in $(seq 100); do grep -q "udp 127.0.0.1:" "$work/serve.out" 2> /dev/null && break; sleep 0.1; done
udp_port=$(sed -n 's/.*udp 127.0.0.1:\([0-9]*\).*/\1/p' "$work/serve.out")
"$cli" simulate "$source_dir/data/cmu/02_01.bvh" --to "127.0.0.1:$udp_port" --fast --seed 5 -q --max-frames 300
sleep 0.5
kill -TERM "$serve_pid"
wait "$serve_pid" || true
"$cli" take export "$work/take.rec" -o "$work/take" -q
take_frames=$(frames_of "$work/take/take.result.npz" pose)
blender_check "$work/take/take.bvh" --bones 24 --fps 60 --frames "$take_frames"
echo "exports stand on the floor at the origin"
