#pragma once
// The frame every live output is sent in (VMC, the WebSocket viewer; docs/output-frame.md): the
// same gravity-aligned, Y-up frame as the offline exports, placed so that the avatar stands on the
// floor (y = 0 at the soles) with its root starting at the horizontal origin. The authors' Unity
// stream keeps their own convention (model frame, relative to the first frame; server.h).
//
// Axes: Y = minus the subject's gravity in the camera frame, X = the camera's x made horizontal,
// Z = X x Y (eval::world_R_camera_gravity_aligned): a person facing the camera faces +Z. With
// face_forward the axes are turned about Y once, at the subject's first frame, so that the root
// faces +Z there.
// Floor: where the soles are. At the subject's first frame, its lowest sole (heel and toe sites,
// and every joint); then, on every frame with a foot on the ground (the estimator's contact
// probability above contact_threshold), the floor follows that frame's lowest sole with the time
// constant floor_follow_s (a first-order low-pass). Frames in the air (a jump) leave it where it is,
// so the avatar leaves the floor; frames on the ground keep the soles on it whatever the estimator's
// translation does vertically (it settles by several centimetres over the first frames, and an
// inertial-only stretch drifts). The estimator's own flat floor (spec §5.4 step 14) is not used: it
// is collected at the foot joints from the first confident contacts, and over simulated walks the
// soles stood 1 to 5 cm below it (docs/output-frame.md).
// Origin: the first frame's root, horizontally.
//
// One OutputFrame per subject, built up front: place() never allocates and never throws.
#include <array>
#include <cstdint>

#include "robustcap/body/body_model.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/live/engine.h"

namespace robustcap::live {

struct OutputFrameOptions {
  // kStart: the output frame above; kCamera: every output as before the output frame, bit for bit
  // (VMC and the viewer in the calibration's model frame, the root where the camera saw it).
  eval::OutputOrigin origin = eval::OutputOrigin::kStart;
  bool face_forward = false;       // turn the axes so that the root faces +Z at the first frame
  // Time constant of the floor following the soles on the ground, s. Short, so that the feet stay
  // on the floor while the estimator's translation drifts vertically (over simulated walks it drifts
  // up to 8 cm/s: 0.05 s kept every sole within 2.6 cm, 0.25 s within 5.2 cm); longer smooths the
  // root's height more.
  double floor_follow_s = 0.05;
  float contact_threshold = 0.5f;  // a foot is on the ground above this contact probability
  // Throws robustcap::Error(kValue) naming the field: floor_follow_s not > 0, a threshold outside [0, 1].
  void validate() const;
};

// One pose in the output frame (right-handed, Y up, metres).
struct PlacedPose {
  Mat3f world_R_root = Mat3f::Identity();
  Vec3f p_world_root = Vec3f::Zero();  // the root (pelvis joint)
  double time_s = 0;  // since the subject's first frame: the readings' timestamps (t_ns), else 60-Hz frames
  float floor_y = 0;  // where the floor was before the shift to y = 0 (gravity-aligned camera frame), m
};

class OutputFrame {
 public:
  // `body` must outlive the frame (the soles are its landmark sites). Throws like validate().
  explicit OutputFrame(const body::BodyModel& body, OutputFrameOptions options = {});

  // Places one pose. `camera_gravity` is the subject's unit "down" in the camera frame. A pose with
  // frame == 0 starts the subject afresh (heading, origin, floor, clock).
  void place(const PoseFrame& frame, const Vec3f& camera_gravity, PlacedPose& out) noexcept;

  const OutputFrameOptions& options() const noexcept { return options_; }

 private:
  const body::BodyModel* body_;
  OutputFrameOptions options_;
  float follow_ = 0;                      // the low-pass weight of one 60-Hz frame
  Mat3f heading_R_ = Mat3f::Identity();   // about Y: face_forward's turn (identity without it)
  Vec3f origin_ = Vec3f::Zero();          // the first root, horizontally (y = 0)
  float floor_y_ = 0;                     // the followed floor, output Y before the shift
  std::int64_t first_t_ns_ = 0;
  std::uint64_t frames_ = 0;              // poses placed since the subject's first frame
  std::array<Mat3f, body::kNumJoints> local_ = math::identity_matrices<body::kNumJoints>();  // FK scratch
  std::array<Mat3f, body::kNumJoints> global_ = math::identity_matrices<body::kNumJoints>();
  std::array<Vec3f, body::kNumJoints> joints_ = math::zero_vectors<body::kNumJoints>();
};

}  // namespace robustcap::live
