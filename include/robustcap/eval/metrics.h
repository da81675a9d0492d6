#pragma once
// Pose and trajectory error metrics: the method's evaluation protocol (spec §2 Procrustes, §9.2
// MPJPE / PA-MPJPE / PVE / root translation error) and the inertial-capture metrics of the field
// (TransPose / PIP conventions: SIP error, global angular error, joint position error, jitter).
//
// Two levels:
//   * point-set and rotation primitives (procrustes, mean_distance, angle_between_rad, jitter,
//     translation_errors_m) that work on plain spans and are usable on their own;
//   * MetricsModel + evaluate_sequence, which put a predicted and a true motion through the same
//     body (root joint at the origin, root orientation kept, spec §9.2) and report every metric per
//     sequence, per frame and per joint.
// Units are in the names: _m metres, _cm centimetres, _deg degrees, _km_s3 km/s^3.
#include <array>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/math/rotation.h"

namespace robustcap::eval {

using math::Mat3d;
using math::Mat3f;
using math::Vec3d;
using math::Vec3f;

// y ~ scale * rotation * x + translation.
struct Similarity {
  double scale = 1.0;
  Mat3d rotation = Mat3d::Identity();
  Vec3d translation = Vec3d::Zero();

  Vec3d apply(const Vec3d& x) const { return scale * (rotation * x) + translation; }
};

// Spec §2 (SPIN's compute_similarity_transform), in double: the similarity that best maps the
// predicted points onto the true ones in the least-squares sense, reflections excluded.
// `predicted` and `truth` have the same non-zero length (asserted). When the predicted points all
// coincide the scale is 0 and every point maps to the true centroid.
Similarity procrustes(std::span<const Vec3f> predicted, std::span<const Vec3f> truth);

// Mean Euclidean distance between corresponding points (metres in, metres out).
double mean_distance_m(std::span<const Vec3f> a, std::span<const Vec3f> b);
// Mean distance after aligning `predicted` onto `truth` with procrustes().
double procrustes_mean_distance_m(std::span<const Vec3f> predicted, std::span<const Vec3f> truth);

// Geodesic angle between two rotations, the angle of a^T b, in [0, pi]. Computed with atan2 so it
// stays accurate near 0 and near pi (acos of the trace loses half the digits there).
double angle_between_rad(const Mat3f& a, const Mat3f& b);

// Jitter as PIP reports it: the norm of the third finite difference of each point's position times
// fps^3 (m/s^3). `positions` holds `frames` blocks of `num_points` points. Returns frames - 3
// values, the mean over points of each window (window k covers frames k .. k+3); empty for fewer
// than 4 frames.
std::vector<double> jitter_per_frame_m_s3(std::span<const Vec3f> positions, int num_points, double fps);

// How a predicted root trajectory is shifted before comparing it with the truth (spec §9.2).
enum class TranslationAlignment : std::uint8_t {
  kNone,        // as is (AIST++: frame 0 equals the truth by construction)
  kFirstFrame,  // shift so that frame 0 coincides
  kLastFrame,   // shift so that the last frame coincides (TotalCapture)
};
inline constexpr int kNumTranslationAlignments = 3;
inline constexpr std::array<TranslationAlignment, kNumTranslationAlignments> kTranslationAlignments = {
    TranslationAlignment::kNone, TranslationAlignment::kFirstFrame, TranslationAlignment::kLastFrame};
std::string_view to_string(TranslationAlignment alignment) noexcept;  // "none", "first", "last"

// Per frame ||t_pred + shift - t_true||, metres. Same non-zero length (asserted).
std::vector<double> translation_errors_m(std::span<const Vec3f> predicted, std::span<const Vec3f> truth,
                                         TranslationAlignment alignment);

// The points MPJPE and PA-MPJPE are measured on.
enum class KeypointSet : std::uint8_t {
  kSmplJoints24,  // the 24 body joints (no mesh or no regressor given)
  kH36m14,        // the first 14 rows of the Human3.6M regressor applied to the mesh (spec §9.2)
};
std::string_view to_string(KeypointSet set) noexcept;  // "smpl24", "h36m14"
inline constexpr int kNumH36mKeypoints = 14;

// The SIP joints of TransPose/PIP: both hips and both shoulders.
inline constexpr std::array<int, 4> kSipJoints = {1, 2, 16, 17};

struct MetricsOptions {
  // Frame rate of both motions, used by jitter (s^-1). The networks run at 60 fps.
  double fps = 60.0;
  // Whether the root translation error is computed (false for 3DPW: moving camera, spec §9.2).
  bool evaluate_translation = true;
  // Throws robustcap::Error(kValue) when fps is not a finite positive number.
  void validate() const;
};

// Immutable evaluation model: the body both motions are put through and, optionally, the joint
// regressor. Holds a reference to `body`, which must outlive it.
class MetricsModel {
 public:
  // Joints only (or mesh + PVE when the body has a mesh), MPJPE on the 24 joints.
  explicit MetricsModel(const body::BodyModel& body);
  // With a regressor [R, V] row-major (R >= 14, V = the body's vertex count; SPIN's
  // J_regressor_h36m is [17, 6890]): MPJPE and PA-MPJPE on its first 14 rows. Throws
  // robustcap::Error (kUsage when the body has no mesh, kShape for a wrong shape, naming `source`).
  MetricsModel(const body::BodyModel& body, std::span<const float> regressor, std::int64_t rows,
               std::int64_t cols, std::string_view source);

  const body::BodyModel& body() const noexcept { return *body_; }
  KeypointSet keypoint_set() const noexcept { return keypoint_set_; }
  int num_keypoints() const noexcept;
  bool has_mesh() const noexcept { return body_->has_mesh(); }
  // Sparse first 14 regressor rows, (vertex, weight) pairs; empty without a regressor.
  const std::array<std::vector<std::pair<int, float>>, kNumH36mKeypoints>& regressor_rows() const noexcept {
    return regressor_rows_;
  }

 private:
  const body::BodyModel* body_;
  KeypointSet keypoint_set_ = KeypointSet::kSmplJoints24;
  // SPIN's rows have few non-zeros, so the regression is a sparse sum per keypoint.
  std::array<std::vector<std::pair<int, float>>, kNumH36mKeypoints> regressor_rows_;
};

// One motion as evaluate_sequence reads it: `frames` blocks of 24 local rotations (joint 0 = root
// orientation in the camera frame, row-major) and `frames` root joint positions (camera frame, m).
struct MotionView {
  std::span<const Mat3f> pose;
  std::span<const Vec3f> tran;
  int frames = 0;
};

struct SequenceMetrics {
  KeypointSet keypoint_set = KeypointSet::kSmplJoints24;
  int frames = 0;
  bool has_mesh = false;
  bool has_translation = false;

  // Sequence means (the mean over frames of the per-frame values below).
  double mpjpe_m = 0;                  // keypoints pelvis-centred
  double pa_mpjpe_m = 0;               // per-frame Procrustes
  double pve_m = 0;                    // mesh only, else 0
  double sip_error_deg = 0;            // global angular error of joints 1, 2, 16, 17
  double angular_error_deg = 0;        // global angular error over the 24 joints
  double joint_position_error_cm = 0;  // 24 joints, root at the origin
  double jitter_km_s3 = 0;             // of the prediction (0 for fewer than 4 frames)
  double truth_jitter_km_s3 = 0;       // of the truth, for reference
  std::array<double, kNumTranslationAlignments> translation_error_m{};  // by kTranslationAlignments

  // Per frame (size frames; jitter: frames - 3).
  std::vector<double> mpjpe_per_frame_m;
  std::vector<double> pa_mpjpe_per_frame_m;
  std::vector<double> pve_per_frame_m;  // empty without a mesh
  std::vector<double> sip_error_per_frame_deg;
  std::vector<double> angular_error_per_frame_deg;
  std::vector<double> joint_position_error_per_frame_cm;
  std::vector<double> jitter_per_frame_km_s3;
  std::array<std::vector<double>, kNumTranslationAlignments> translation_error_per_frame_m;  // empty if none

  // Per joint (24) and per keypoint (num_keypoints), mean over frames.
  std::array<double, body::kNumJoints> angular_error_per_joint_deg{};
  std::array<double, body::kNumJoints> position_error_per_joint_cm{};
  std::vector<double> mpjpe_per_keypoint_m;
};

// Puts both motions through `model` (root at the origin, root orientation kept) and computes every
// metric. Translation errors only when options.evaluate_translation and both tran spans are given.
// Throws robustcap::Error(kShape) when the motions disagree in frame count or span sizes (the
// message names `predicted_name` and `truth_name`), kValue for zero frames.
SequenceMetrics evaluate_sequence(const MetricsModel& model, const MotionView& predicted, const MotionView& truth,
                                  const MetricsOptions& options = {}, std::string_view predicted_name = "prediction",
                                  std::string_view truth_name = "truth");

// The unweighted mean over sequences of every sequence-level number (spec §9.2). Per-frame vectors
// stay empty; per-joint arrays are averaged. Throws kValue for an empty list or mixed keypoint sets.
SequenceMetrics mean_over_sequences(std::span<const SequenceMetrics> sequences);

}  // namespace robustcap::eval
