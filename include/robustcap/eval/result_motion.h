#pragma once
// An estimator result as a Y-up world motion, for BVH and other motion writers.
//
// The result lives in the camera frame (OpenCV: x right, y down, z forward); motion files are
// Y-up. The world here is the camera's axes turned about x by 180 degrees (x right, y up, z toward
// the viewer), so the figure stands upright in Blender and other viewers. It lives in eval because
// that is the lowest layer that sees both the fusion result and the motion type.
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/motion/motion.h"

namespace robustcap::eval {

// world_R_camera = diag(1, -1, -1).
math::Mat3f world_R_camera_y_up() noexcept;

// The result's motion in that world at the result's fps: joint 0 and the root position rotated by
// world_R_camera, the other local rotations as they are. Throws robustcap::Error(kShape) when the
// result has no root positions for its frames.
motion::Motion result_to_motion(const fusion::SequenceResult& result);

}  // namespace robustcap::eval
