#include "robustcap/eval/result_motion.h"

#include <cmath>

#include "robustcap/base/error.h"
#include "robustcap/motion/floor_placement.h"

namespace robustcap::eval {

std::optional<OutputOrigin> parse_output_origin(std::string_view text) noexcept {
  if (text == "start") return OutputOrigin::kStart;
  if (text == "camera") return OutputOrigin::kCamera;
  return std::nullopt;
}

math::Mat3f world_R_camera_y_up() noexcept { return math::Vec3f(1.0f, -1.0f, -1.0f).asDiagonal(); }

math::Mat3f world_R_camera_gravity_aligned(const math::Vec3f& camera_gravity) noexcept {
  const math::Vec3f up = -camera_gravity.normalized();
  // X: the camera's right made horizontal; a camera looking straight down or up has its x horizontal
  // already, one rolled by 90 degrees uses its z instead.
  math::Vec3f x = math::Vec3f::UnitX() - up.dot(math::Vec3f::UnitX()) * up;
  if (x.norm() < 1e-3f) x = math::Vec3f::UnitZ() - up.dot(math::Vec3f::UnitZ()) * up;
  x.normalize();
  const math::Vec3f z = x.cross(up);
  math::Mat3f world_R_camera;
  world_R_camera.row(0) = x.transpose();
  world_R_camera.row(1) = up.transpose();
  world_R_camera.row(2) = z.transpose();
  return world_R_camera;
}

motion::Motion result_to_motion(const fusion::SequenceResult& result, const body::BodyModel& body,
                                const ResultMotionOptions& options) {
  const int T = result.frames;
  if (result.p_camera_root.size() != static_cast<std::size_t>(T) ||
      result.pose.size() != static_cast<std::size_t>(T) * body::kNumJoints)
    throw Error(ErrorKind::kShape, "result: expected " + std::to_string(T) + " root positions and " +
                                       std::to_string(T * body::kNumJoints) + " rotations, got " +
                                       std::to_string(result.p_camera_root.size()) + " and " +
                                       std::to_string(result.pose.size()));
  const bool at_start = options.origin == OutputOrigin::kStart;
  const math::Mat3f world_R_camera =
      at_start ? world_R_camera_gravity_aligned(options.camera_gravity) : world_R_camera_y_up();
  motion::Motion motion;
  motion.fps = result.fps;
  motion.resize(T);
  for (int t = 0; t < T; ++t) {
    math::Mat3f* rot = motion.frame_rotations(t);
    for (int j = 0; j < body::kNumJoints; ++j) rot[j] = result.pose[static_cast<std::size_t>(t) * body::kNumJoints + j];
    rot[0] = world_R_camera * rot[0];
    motion.root_positions[t] = world_R_camera * result.p_camera_root[t];
  }
  if (at_start && T > 0) motion::place_on_floor_at_origin(motion, body);
  return motion;
}

}  // namespace robustcap::eval
