#include "robustcap/motion/floor_placement.h"

#include <algorithm>
#include <array>
#include <limits>
#include <span>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"

namespace robustcap::motion {

namespace {

// The lowest sole site along `up`.
float lowest_site_height(const body::BodyModel& body, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                         const Vec3f& up) noexcept {
  float lowest = std::numeric_limits<float>::infinity();
  for (int landmark : body::kSoleLandmarks) {
    const Vec3f sole = body::site_position(body, body.landmark_sites()[static_cast<std::size_t>(landmark)], global, joints);
    lowest = std::min(lowest, sole.dot(up));
  }
  return lowest;
}

struct LowestPoints {
  float joint_y = std::numeric_limits<float>::infinity();
  float sole_y = std::numeric_limits<float>::infinity();
};

LowestPoints lowest_points(const Motion& motion, const body::BodyModel& body) {
  if (motion.frames() == 0)
    throw Error(ErrorKind::kShape, (motion.source.empty() ? std::string("motion") : motion.source) +
                                       ": expected at least one frame to find the floor, got none");
  std::array<Mat3f, body::kNumJoints> global;
  std::array<Vec3f, body::kNumJoints> joints;
  LowestPoints lowest;
  for (int t = 0; t < motion.frames(); ++t) {
    body::forward_kinematics(body, std::span<const Mat3f>(motion.frame_rotations(t), body::kNumJoints),
                             motion.root_positions[static_cast<std::size_t>(t)], global, joints);
    for (const Vec3f& joint : joints) lowest.joint_y = std::min(lowest.joint_y, joint.y());
    lowest.sole_y = std::min(lowest.sole_y, lowest_site_height(body, global, joints, Vec3f::UnitY()));
  }
  return lowest;
}

}  // namespace

float lowest_sole_height(const body::BodyModel& body, std::span<const Mat3f> global, std::span<const Vec3f> joints,
                         const Vec3f& up) noexcept {
  float lowest = lowest_site_height(body, global, joints, up);
  for (const Vec3f& joint : joints) lowest = std::min(lowest, joint.dot(up));
  return lowest;
}

float lowest_sole_height(const Motion& motion, const body::BodyModel& body) {
  const LowestPoints lowest = lowest_points(motion, body);
  return std::min(lowest.joint_y, lowest.sole_y);
}

float lowest_joint_height(const Motion& motion, const body::BodyModel& body) {
  return lowest_points(motion, body).joint_y;
}

Vec3f place_on_floor_at_origin(Motion& motion, const body::BodyModel& body) {
  const float floor_y = lowest_sole_height(motion, body);
  const Vec3f& start = motion.root_positions.front();
  const Vec3f offset(-start.x(), -floor_y, -start.z());
  for (Vec3f& p : motion.root_positions) p += offset;
  return offset;
}

}  // namespace robustcap::motion
