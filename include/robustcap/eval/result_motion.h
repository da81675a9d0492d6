#pragma once
// An estimator result as a Y-up world motion, for BVH, AMASS and other motion writers.
//
// The result lives in the camera frame (OpenCV: x right, y down, z forward); motion files are
// Y-up. The output frame (docs/output-frame.md) is gravity-aligned: Y is "up" (minus the camera-frame
// gravity), X the camera's x made horizontal, Z = X x Y (toward the camera, horizontally). With
// OutputOrigin::kStart it is then translated so that the body stands on the floor (y = 0 at the
// lowest sole over the take) with the first frame's root at the horizontal origin, as Blender and
// game engines expect; with kCamera the root stays where the camera saw it, in the camera's axes
// turned about x by 180 degrees (the output of robustcap before the output frame, bit for bit).
// It lives in eval because that is the lowest layer that sees both the fusion result and the
// motion type.
#include <optional>
#include <string_view>

#include "robustcap/body/body_model.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/motion/motion.h"

namespace robustcap::eval {

enum class OutputOrigin {
  kStart,   // on the floor, first root at x = z = 0 (the default of every exporter)
  kCamera,  // the camera-relative root, camera axes turned about x by 180 degrees
};
// "start" / "camera"; nullopt for anything else.
std::optional<OutputOrigin> parse_output_origin(std::string_view text) noexcept;

// world_R_camera = diag(1, -1, -1): the kCamera axes.
math::Mat3f world_R_camera_y_up() noexcept;

// The gravity-aligned output axes for a unit "down" in the camera frame: rows X, Y, Z of the output
// frame in camera coordinates, Y = -camera_gravity. For gravity (0, 1, 0) it is world_R_camera_y_up().
// A camera x (nearly) parallel to gravity falls back on the camera's z for X's direction.
math::Mat3f world_R_camera_gravity_aligned(const math::Vec3f& camera_gravity) noexcept;

struct ResultMotionOptions {
  OutputOrigin origin = OutputOrigin::kStart;
  // Unit "down" in the camera frame (the recording's gravity, else the estimator's default); kStart only.
  math::Vec3f camera_gravity{0.0f, 1.0f, 0.0f};
};

// The result's motion in the output frame at the result's fps: joint 0 and the root position
// rotated into it, the other local rotations as they are; with kStart, the floor placement of
// motion/floor_placement.h (which needs `body`, the body the result is shown on). Throws
// robustcap::Error(kShape) when the result has no root positions for its frames.
motion::Motion result_to_motion(const fusion::SequenceResult& result, const body::BodyModel& body,
                                const ResultMotionOptions& options = {});

}  // namespace robustcap::eval
