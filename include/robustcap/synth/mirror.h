#pragma once
// Left-right mirroring of a motion (training augmentation).
#include "robustcap/motion/motion.h"

namespace robustcap::synth {

using math::Mat3f;
using math::Vec3f;

// The joint that mirrors each joint (left <-> right, centre joints map to themselves).
int mirrored_joint(int joint) noexcept;

// Reflects the motion through the world plane x = 0 (SMPL's +X is the subject's left): every local
// rotation becomes M R M with M = diag(-1, 1, 1) and moves to the mirrored joint, root x is negated.
// The rest skeleton is nearly symmetric, so the mirrored motion is a plausible motion of the same
// body; mirroring twice gives the original back exactly.
motion::Motion mirror_motion(const motion::Motion& motion);

}  // namespace robustcap::synth
