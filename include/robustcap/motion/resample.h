#pragma once
// Resampling a Motion to any frame rate: rotations by quaternion slerp, root positions by lerp.
//
// The output keeps the clip's duration: N_out = round((N - 1) * fps_out / fps_in) + 1 frames at
// t_k = k / fps_out; a sample past the last source frame (when rounding up) takes the last frame.
#include "robustcap/motion/motion.h"

namespace robustcap::motion {

// Throws kValue for a target rate <= 0 or a clip rate <= 0. A clip of 0 or 1 frames is returned
// with the new rate.
Motion resample(const Motion& motion, double target_fps);

// The same path played `speed` times as fast (a time warp, for training augmentation): the clip
// resampled to fps / speed and relabelled as fps, so its duration becomes duration / speed while
// every pose and root position of the original stays on the path. Throws kValue for a speed <= 0.
Motion change_speed(const Motion& motion, double speed);

}  // namespace robustcap::motion
