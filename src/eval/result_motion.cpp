#include "robustcap/eval/result_motion.h"

#include "robustcap/base/error.h"

namespace robustcap::eval {

math::Mat3f world_R_camera_y_up() noexcept { return math::Vec3f(1.0f, -1.0f, -1.0f).asDiagonal(); }

motion::Motion result_to_motion(const fusion::SequenceResult& result) {
  const int T = result.frames;
  if (result.p_camera_root.size() != static_cast<std::size_t>(T) ||
      result.pose.size() != static_cast<std::size_t>(T) * body::kNumJoints)
    throw Error(ErrorKind::kShape, "result: expected " + std::to_string(T) + " root positions and " +
                                       std::to_string(T * body::kNumJoints) + " rotations, got " +
                                       std::to_string(result.p_camera_root.size()) + " and " +
                                       std::to_string(result.pose.size()));
  const math::Mat3f world_R_camera = world_R_camera_y_up();
  motion::Motion motion;
  motion.fps = result.fps;
  motion.resize(T);
  for (int t = 0; t < T; ++t) {
    math::Mat3f* rot = motion.frame_rotations(t);
    for (int j = 0; j < body::kNumJoints; ++j) rot[j] = result.pose[static_cast<std::size_t>(t) * body::kNumJoints + j];
    rot[0] = world_R_camera * rot[0];
    motion.root_positions[t] = world_R_camera * result.p_camera_root[t];
  }
  return motion;
}

}  // namespace robustcap::eval
