#pragma once
// The online estimator: the method's per-frame algorithm (spec §5.4), one instance per stream.
//
// Estimator holds the per-stream state (the six LSTM states, the last foot positions and root,
// the floor samples, the feedback flag, the live-mode cache) and scratch buffers sized at
// construction; the weights and the body are shared and must outlive it. step() never allocates
// and never throws: a bad frame is reported by the returned Status and leaves the state untouched.
#include <array>
#include <cstdint>
#include <memory>
#include <optional>

#include "robustcap/base/status.h"
#include "robustcap/body/body_model.h"
#include "robustcap/body/skeleton.h"
#include "robustcap/fusion/estimator_options.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sensor_frame.h"
#include "robustcap/math/filled.h"
#include "robustcap/math/rotation.h"

namespace robustcap::fusion {

using math::Mat3f;
using math::Vec3f;

inline constexpr int kNumBodyJoints = body::kNumJoints - 1;  // joints 1..23, what the joint nets predict
inline constexpr int kNumFeet = 2;                          // 0 = left foot (joint 10), 1 = right (11)

// Per-call flags of spec §5.3.
struct FrameOptions {
  // Treat this frame as the first of a sequence: the visual branch runs whatever the confidence and
  // the root comes from rnn6 (spec §5.4 steps 5, 15).
  bool first_frame = false;
  // Known root position (camera frame, metres) for this frame: it overrides the estimate.
  std::optional<Vec3f> first_tran;
};

// Which lines of the algorithm ran (the reference's br_* flags).
struct Branches {
  bool visual = false;             // rnn4 on the real keypoints
  bool rnn6_first_frame = false;   // the extra first-frame rnn6 step
  bool high = false;               // c >= conf_hi: vision joints only
  bool lerp = false;               // conf_lo < c < conf_hi
  bool low = false;                // c <= conf_lo: inertial joints only
  bool feedback = false;           // rnn2 state replaced by init_net(joints)
  bool velocity = false;           // root displacement from rnn3's velocity
  bool footlock = false;           // root displacement from the supporting foot
  bool tran_from_v = false;        // no previous root: t = d
  bool visual_blend_zone = false;  // the c >= conf_hi blend block
  bool jump = false;               // t = p_c (visual root too far)
  bool blend = false;              // t lerped toward p_c
  bool floor_collect_p0 = false;   // floor sample from foot 0
  bool floor_collect_p1 = false;   // floor sample from foot 1
  bool floor_fix_p1 = false;       // flat-floor correction with foot 1
  bool floor_fix_p0 = false;       // flat-floor correction with foot 0
  bool override_first_tran = false;
  bool override_pc = false;
  bool mesh_fk = false;            // synthetic landmarks recomputed this frame
  bool reproj = false;             // closed-form reprojection step
  bool vision_updater = false;     // synthetic-keypoint steps of rnn6 and rnn4
};

// The result of one frame plus the intermediates the authors' reference records, so that tests
// can compare every stage. Fixed-size: filling it never allocates.
struct Estimate {
  // Output (spec §5.4 step 20).
  std::array<Mat3f, body::kNumJoints> local_rotations = math::identity_matrices<body::kNumJoints>();  // joint 0: camera_R_root
  Vec3f p_camera_root = Vec3f::Zero();                     // root (pelvis joint) position, metres
  double confidence = 0;                                   // mean landmark confidence c
  std::array<float, kNumFeet> contact{};                   // sigmoid(rnn8): left, right foot
  Branches branches;

  // Intermediates (valid when the corresponding stage ran this frame; see `branches`), in step
  // order. The kNumBodyJoints arrays hold joints 1..23 relative to the root. The name each has in the authors'
  // reference records (tests/data/reference) is in brackets.
  std::array<Vec3f, kNumBodyJoints> inertial_joints_root = math::zero_vectors<kNumBodyJoints>();  // rnn2, root frame [j3dr_i]
  Vec3f root_velocity_div3_root = Vec3f::Zero();  // rnn3: root velocity (m/s) / 3, root frame [vr]
  std::array<Vec3f, kNumBodyJoints> visual_joints_camera = math::zero_vectors<kNumBodyJoints>();  // rnn4 on the real keypoints [j3dc]
  bool has_visual_root = false;                   // rnn6 ran on real data this frame
  Vec3f visual_root_camera = Vec3f::Zero();       // its last output p_c: root position, camera frame [pc]
  double visual_weight = 0;                       // weight of the visual joints in the lerp regime [k_lerp]
  std::array<Vec3f, kNumBodyJoints> fused_joints_root = math::zero_vectors<kNumBodyJoints>();  // fed to rnn7/rnn8, root frame [j3dr]
  std::array<float, body::kNumJoints * 6> global_6d_root{};  // rnn7: 24 x 6D global rotations, root frame [poseg6d]
  std::array<Vec3f, kNumFeet> foot_offsets_camera = math::zero_vectors<kNumFeet>();  // feet - root, camera frame [pfoot]
  Vec3f root_displacement_camera = Vec3f::Zero();  // root displacement of step 12 [disp]
  Vec3f root_after_displacement = Vec3f::Zero();   // root after step 12 [tran_disp]
  Vec3f root_after_blend = Vec3f::Zero();          // after step 13 [tran_blend]
  Vec3f root_after_floor = Vec3f::Zero();          // after step 14 [tran_floor]
  Vec3f root_after_override = Vec3f::Zero();       // after step 15 [tran_override]
  Vec3f root_after_reprojection = Vec3f::Zero();   // after step 18 (= p_camera_root) [tran_reproj]
  // The synthetic landmarks used this frame and the joints of the FK of (pose, root), camera frame.
  std::array<Vec3f, body::kNumLandmarks> synthetic_landmarks_camera = math::zero_vectors<body::kNumLandmarks>();  // [m33]
  std::array<Vec3f, body::kNumJoints> synthetic_joints_camera = math::zero_vectors<body::kNumJoints>();  // [jw]
  std::array<Vec3f, kNumBodyJoints> updater_visual_joints_camera = math::zero_vectors<kNumBodyJoints>();  // rnn4 in the vision updater [upd_rnn4_out]
  int floor_samples = 0;                         // floor samples after the frame [floor_len]
  std::array<int, kNumNets> net_steps{};         // steps of each network this frame, by Net index [ncalls]
};

namespace detail {
struct EstimatorState;  // src/fusion/estimator_state.h
}
class EstimatorBatch;

class Estimator {
 public:
  // `weights` and `body` must outlive the estimator. Throws robustcap::Error(kUsage) when the
  // options are invalid.
  Estimator(const MethodWeights& weights, const body::BodyModel& body, EstimatorOptions options = {});
  ~Estimator();
  Estimator(Estimator&&) noexcept;
  Estimator& operator=(Estimator&&) noexcept;
  Estimator(const Estimator&) = delete;
  Estimator& operator=(const Estimator&) = delete;

  const EstimatorOptions& options() const noexcept { return options_; }

  // Starts a new sequence (the original's reset_states): LSTM states zero, no previous feet or
  // root, no floor samples, feedback armed. Like the original, the live-mode counter and cache are
  // kept.
  void reset() noexcept;
  // Unit gravity ("down") in the camera frame, e.g. camera_R_world (0, -1, 0). Used as given.
  void set_gravity(const Vec3f& camera_gravity) noexcept { camera_gravity_ = camera_gravity; }
  const Vec3f& gravity() const noexcept { return camera_gravity_; }

  // Processes one frame. On a bad frame (what check_sensor_frame refuses, or a non-finite
  // first_tran) returns a failure naming the array and entry, leaves the state untouched and does
  // not write `out`.
  Status step(const SensorFrame& frame, const FrameOptions& frame_options, Estimate& out) noexcept;

  // Checks a frame without running it (what step() rejects): check_sensor_frame plus first_tran.
  static Status validate_frame(const SensorFrame& frame, const FrameOptions& frame_options) noexcept;

  // Floor samples collected so far and whether the rnn2 feedback is still armed.
  int floor_samples() const noexcept;
  bool feedback_armed() const noexcept;

 private:
  friend class EstimatorBatch;  // steps many estimators' frames in lockstep (estimator_batch.h)
  const MethodWeights* weights_;
  const body::BodyModel* body_;
  EstimatorOptions options_;
  Vec3f camera_gravity_;
  std::unique_ptr<detail::EstimatorState> state_;
};

}  // namespace robustcap::fusion
