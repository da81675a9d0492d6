#pragma once
// Offline refinement of a whole sequence after the online pass (spec §8): a temporal
// SMPLify-style fit of the per-frame pose (24 axis-angles, root included) and root position to the
// 2D landmarks in pixels, regularised by a pose prior, an angle prior, 3D consistency with the
// online estimate, agreement with the IMU orientations and 2D/3D smoothness. Solved with Ceres
// (Levenberg-Marquardt, automatic derivatives through a templated forward kinematics and the
// landmark sites) over consecutive windows, so memory stays bounded however long the take.
//
// Every term's value is "weight² × the spec's sum" (the weights below are the spec's square roots),
// so `TermCosts` reads in the spec's units. See docs/refinement.md.
#include <array>
#include <functional>
#include <span>
#include <string>

#include "robustcap/body/body_model.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/refine/pose_prior.h"

namespace robustcap::refine {

using math::Mat3f;
using math::Vec3f;

// The terms of the objective, in the order TermCosts lists them.
enum class Term : std::uint8_t { kReprojection, kPosePrior, kAnglePrior, kConsistency3d, kImu, kSmooth2d, kSmooth3d };
inline constexpr int kNumTerms = 7;
std::string_view to_string(Term term) noexcept;  // "reprojection", "pose_prior", ...

// How the IMU orientation term is built.
enum class ImuTerm : std::uint8_t {
  kRotationDistance,  // ‖log(R_imuᵀ G_j)‖², with its gradient (robustcap's default)
  kOriginal,          // the original: the squared axis-angle difference, on detached data (no gradient)
};

struct RefineWeights {  // each the square root of the spec's weight²
  double reprojection = 1.0;
  double pose_prior = 0.1;
  double angle_prior = 15.2;
  double consistency_3d = 1.0;
  double imu = 0.5;
  double smooth_2d = 0.01;
  double smooth_3d = 1.0;
};

struct RefineOptions {
  RefineWeights weights;
  ImuTerm imu_term = ImuTerm::kRotationDistance;
  double robust_sigma_px = 100.0;  // Geman-McClure scale of the reprojection term
  // Spec §8's gate: when frame 0's mean (over the 33 landmarks) reprojection term of the online
  // estimate exceeds this, the sequence is returned unchanged.
  double gate = 20000.0;
  bool use_head = false;           // keep the eye, ear and mouth landmarks 1-9 (spec §8 `use_head`)
  // The L1 smoothness terms are made differentiable at 0 as e²/√(e² + ε²) per coordinate.
  double smooth_epsilon_px = 1.0;
  double smooth_epsilon_m = 0.001;
  // Frames with no landmark confidence above this keep the online pose (nothing to fit there;
  // the priors alone would only pull the pose away from the sensors' estimate).
  double min_confidence = 0.0;
  int window_frames = 60;          // frames solved together; windows chain through their last frame
  // Each window is solved in two stages with Levenberg-Marquardt. First the root positions alone,
  // the poses held at the online estimate (where the body stands follows from the landmarks once its
  // pose is given), then everything with steps bounded by `max_step` (the trust region's radius,
  // radians and metres). The bound is what keeps the fit near the online estimate: with the spec's
  // weights the 3D terms (m²) are 10⁴-10⁶ times smaller than the reprojection (px²), so a fully
  // converged fit follows the 2D landmarks into depth-ambiguous poses; the original's L-BFGS
  // (lr 0.001, at most 25 evaluations) is bounded likewise. docs/refinement.md has the measurements.
  int translation_iterations = 10;
  int max_iterations = 10;         // second-stage iterations per window
  double max_step = 0.1;
  int threads = 0;                 // Ceres threads; 0 = all cores
  // Throws robustcap::Error(kValue) naming the field.
  void validate() const;
};

// The per-term values of the objective over the sequence (spec units, weight² included).
struct TermCosts {
  std::array<double, kNumTerms> value{};
  double total() const noexcept;
};

struct RefineReport {
  bool gated = false;               // the gate kept the online result
  int windows = 0;
  int frames_fitted = 0;            // frames whose pose was optimised (the others had no landmarks)
  TermCosts before, after;
  // Mean pixel distance between the projected model landmarks and the keypoints, over the
  // landmarks the objective uses with confidence > 0.5.
  double reprojection_px_before = 0, reprojection_px_after = 0;
  double seconds = 0;
};

// What the refinement needs from the sensor file: the keypoints (K⁻¹ applied, as stored), the
// camera-frame IMU orientations and the camera's intrinsics.
struct RefineInputs {
  std::string source;                   // for messages
  int frames = 0;
  std::span<const float> kp2d;          // frames x 33 x 3: x, y on the z = 1 plane, confidence
  std::span<const float> imu_ori;       // frames x 6 x 9: camera_R_bone, row-major
  math::Mat3d K = math::Mat3d::Identity();  // pixels
};

// The inputs of a sensor recording seen by a camera with intrinsics K (pixels), named `source` in
// messages. The spans point into `recording`: keep it alive while the inputs are used.
RefineInputs inputs_of(const fusion::SensorRecording& recording, const math::Mat3d& K, std::string source);

// Reads the camera intrinsics `cam_K` [3,3] of a sensor file; throws robustcap::Error(kMissing)
// naming the file when it has none ("pass --K fx,fy,cx,cy"), kValue when it is not a camera matrix.
math::Mat3d read_camera_intrinsics(const io::NpzFile& sensor_file);
// Parses "fx,fy,cx,cy" (pixels). Throws kUsage naming the option.
math::Mat3d parse_intrinsics(std::string_view text);

// Called after each window with (frames done, total).
using RefineProgress = std::function<void(int done, int total)>;

// Refines `online` (pose: local rotations with joint 0 = camera_R_root; p_camera_root) and returns
// the refined result (confidence, contact and regime copied from `online`). Throws
// robustcap::Error naming both sources when the frame counts differ (kShape) or a value is not
// finite (kValue).
fusion::SequenceResult refine_sequence(const body::BodyModel& body, const PosePrior& prior, const RefineInputs& inputs,
                                       const fusion::SequenceResult& online, const RefineOptions& options = {},
                                       RefineReport* report = nullptr, const RefineProgress& progress = {});

// The objective's terms at a given result (for reports and tests); same conventions as above.
TermCosts evaluate_terms(const body::BodyModel& body, const PosePrior& prior, const RefineInputs& inputs,
                         const fusion::SequenceResult& initial, const fusion::SequenceResult& result,
                         const RefineOptions& options = {});

// Mean pixel distance of the landmarks the objective uses with confidence > 0.5; NaN when no
// landmark of any frame qualifies (no keypoints).
double mean_reprojection_px(const body::BodyModel& body, const RefineInputs& inputs, const fusion::SequenceResult& result,
                            const RefineOptions& options = {});

}  // namespace robustcap::refine
