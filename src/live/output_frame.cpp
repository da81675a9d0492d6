#include "robustcap/live/output_frame.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/body/kinematics.h"
#include "robustcap/motion/floor_placement.h"

namespace robustcap::live {

void OutputFrameOptions::validate() const {
  if (!(floor_follow_s > 0) || !std::isfinite(floor_follow_s))
    throw Error(ErrorKind::kValue,
                "OutputFrameOptions.floor_follow_s: expected > 0 seconds, got " + std::to_string(floor_follow_s));
  if (!(contact_threshold >= 0.0f && contact_threshold <= 1.0f))
    throw Error(ErrorKind::kValue,
                "OutputFrameOptions.contact_threshold: expected 0..1, got " + std::to_string(contact_threshold));
}

OutputFrame::OutputFrame(const body::BodyModel& body, OutputFrameOptions options) : body_(&body), options_(options) {
  options_.validate();
  follow_ = static_cast<float>(1.0 - std::exp(-1.0 / (60.0 * options_.floor_follow_s)));
}

namespace {

// The turn about Y that brings the root's forward axis (SMPL +Z), made horizontal, onto +Z. A root
// whose forward is (nearly) vertical leaves the heading as it is.
Mat3f face_forward_turn(const Mat3f& world_R_root) noexcept {
  const Vec3f forward = world_R_root.col(2);
  const float yaw = std::atan2(forward.x(), forward.z());  // the forward's heading from +Z towards +X
  if (std::hypot(forward.x(), forward.z()) < 1e-3f) return Mat3f::Identity();
  return math::axis_angle_to_matrix(Vec3f(0.0f, -yaw, 0.0f));
}

}  // namespace

void OutputFrame::place(const PoseFrame& frame, const Vec3f& camera_gravity, PlacedPose& out) noexcept {
  const bool first = frame.frame == 0 || frames_ == 0;
  Mat3f world_R_camera = eval::world_R_camera_gravity_aligned(camera_gravity);
  if (first) heading_R_ = options_.face_forward ? face_forward_turn(world_R_camera * frame.local_rotations[0]) : Mat3f::Identity();
  world_R_camera = heading_R_ * world_R_camera;
  out.world_R_root = world_R_camera * frame.local_rotations[0];
  const Vec3f p_world = world_R_camera * frame.p_camera_root;
  if (first) {
    frames_ = 0;
    first_t_ns_ = frame.t_ns;
    origin_ = Vec3f(p_world.x(), 0.0f, p_world.z());
  }

  // The floor: this pose's lowest sole (FK with joint 0 turned into the output frame) at the first
  // frame, followed on frames with a foot on the ground.
  const bool on_ground = std::max(frame.contact[0], frame.contact[1]) > options_.contact_threshold;
  if (first || on_ground) {
    local_ = frame.local_rotations;
    local_[0] = out.world_R_root;
    body::forward_kinematics(*body_, local_, p_world, global_, joints_);
    const float sole = motion::lowest_sole_height(*body_, global_, joints_, Vec3f::UnitY());
    floor_y_ = first ? sole : floor_y_ + follow_ * (sole - floor_y_);
  }
  out.floor_y = floor_y_;
  out.p_world_root = p_world - Vec3f(origin_.x(), floor_y_, origin_.z());
  out.time_s = frame.t_ns > 0 && first_t_ns_ > 0 ? static_cast<double>(frame.t_ns - first_t_ns_) * 1e-9
                                                 : static_cast<double>(frames_) / 60.0;
  ++frames_;
}

}  // namespace robustcap::live
