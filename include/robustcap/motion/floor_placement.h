#pragma once
// Where a Y-up motion stands: the lowest sole over the take, and the translation that puts it on
// the floor (y = 0) with the first frame's root at the horizontal origin. Exported motion is placed
// this way so that Blender, game engines and other viewers show the body standing on their ground
// plane at the origin (docs/output-frame.md).
//
// The whole-take functions are offline code: they allocate per call, not per frame. The per-frame
// ones (a posed frame's lowest sole) never allocate: the live output
// frame (live/output_frame.h) calls them per pose.
#include <span>

#include "robustcap/body/body_model.h"
#include "robustcap/motion/motion.h"

namespace robustcap::motion {

// The lowest point of one posed frame along `up` (a unit vector in the frame of `global` and
// `joints`, which body::forward_kinematics wrote): the lower of the heel and toe sites (landmarks
// 29-32) and every joint, as a height along `up` (metres).
float lowest_sole_height(const body::BodyModel& body, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                         const Vec3f& up) noexcept;

// The lowest point of the body over the take, Y in the motion's frame (metres): per frame the lower
// of the heel and toe sites (landmarks 29-32, on the sole; docs/body-sites.md) and every joint, then
// the minimum over frames. A whole-take minimum, not a percentile, so that no frame goes below the
// floor. Throws robustcap::Error(kShape) when the motion has no frames.
float lowest_sole_height(const Motion& motion, const body::BodyModel& body);

// The lowest joint over the take, Y in the motion's frame (metres). Throws like lowest_sole_height.
float lowest_joint_height(const Motion& motion, const body::BodyModel& body);

// Translates every root position by the same vector: the lowest sole over the take to y = 0 and
// frame 0's root to x = z = 0. Rotations are untouched. Returns the translation added. Throws like
// lowest_sole_height.
Vec3f place_on_floor_at_origin(Motion& motion, const body::BodyModel& body);

}  // namespace robustcap::motion
