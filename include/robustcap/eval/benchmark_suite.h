#pragma once
// A fixed evaluation suite: held-out motions through synthetic sensors under named vision
// conditions, the estimator over each, and the metrics of every run grouped for a table.
//
// For every clip the suite synthesises, with seeds that depend only on the suite seed and the
// clip's name (so adding a clip never changes another's numbers):
//   * six virtual IMUs (spec §6.1-6.2) and the 2D keypoints of a level webcam-like camera in front
//     of the subject (synth::framing_camera), with the parametric detector confidences and noise;
//   * per vision preset (`none`, `light`, `heavy`, synth/vision_failure.h) its failure episodes;
//   * the known root position of frame 0 (the evaluation protocol of spec §9.1).
// Then the estimator runs once per preset (fusion) and once with every confidence 0 (IMU only).
// Metrics per run (spec §9.2 and the field's): MPJPE and PA-MPJPE on the 24 joints (root aligned),
// the global angular error, the root position error without alignment, the jitter, and the joint
// error of the frames in each confidence regime (high, lerp, low; spec §5.4 steps 5-6).
#include <array>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "robustcap/body/body_model.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/motion/motion.h"
#include "robustcap/refine/pose_prior.h"
#include "robustcap/refine/refinement.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/sensor_synthesis.h"

namespace robustcap::eval {

// One motion of a suite, at the networks' rate (60 fps), in its own Y-up world.
struct SuiteClip {
  std::string name;   // unique within the suite: "02_01", "HDM_bd_kick_001_120"
  std::string group;  // the table it is counted in: "held-out CMU", "HDM05"
  motion::Motion motion;
};

// Other weights whose output the suite compares with the main weights' on every online run: the
// same networks at another precision (fusion::MethodWeights::with_precision), to measure what a
// fast path changes. `name` labels the rows ("bf16", "int8").
struct ComparedWeights {
  std::string name;
  fusion::MethodWeights weights;
};

struct SuiteOptions {
  std::uint64_t seed = 2023;                              // with the clip name, seeds every draw
  std::vector<std::string> vision = {"none", "light", "heavy"};  // fusion runs, by vision preset
  bool imu_only = true;                                   // also run with every confidence 0
  int threads = 0;                                        // clips in parallel; 0 = all cores
  synth::FramingCameraOptions camera;                     // the camera of every clip
  synth::SensorSynthesisOptions synthesis;                // IMU and keypoint synthesis
  fusion::EstimatorOptions estimator;                     // camera_gravity is set per clip
  // Offline refinement (spec §8) after the online pass of these conditions ("imu_only" or a preset
  // of `vision`): each adds the condition "<condition>+refine", and with refine_original_too also
  // "<condition>+refine-original" (the original IMU term). Needs `prior`. Each clip's refinement
  // runs on one thread (the clips run in parallel).
  std::vector<std::string> refine;
  bool refine_original_too = false;
  const refine::PosePrior* prior = nullptr;
  refine::RefineOptions refine_options;
  // Each online run (imu_only and the presets, not the refined ones) is repeated with these weights
  // on the same sensors; SuiteRun::differences keeps how far each output is from the main one.
  std::vector<ComparedWeights> compare;
  // Throws robustcap::Error(kValue) for an unknown preset, no run at all or threads < 0.
  void validate() const;
};

inline constexpr const char* kImuOnlyCondition = "imu_only";
inline constexpr const char* kRefineSuffix = "+refine";
inline constexpr const char* kRefineOriginalSuffix = "+refine-original";
inline constexpr int kMinSuiteFrames = 20;  // a third of a second at 60 fps (the presets squeeze into it)

// How far another run's output is from the main run's on the same sensors (SuiteOptions::compare).
struct OutputDifference {
  std::string name;             // ComparedWeights::name
  double joint_angle_deg = 0;   // mean over frames and the 24 joints of the angle between local rotations
  double max_joint_angle_deg = 0;  // the largest single joint-frame angle
  double root_cm = 0;           // mean distance between the root positions
  double max_root_cm = 0;
};

// The difference of `other` to `main` (same frame count): angles of main^T other per joint and
// frame, computed in double from the axis and trace parts (exact near zero), and root distances.
OutputDifference difference_between(const std::string& name, const fusion::SequenceResult& main,
                                    const fusion::SequenceResult& other);

// One estimator run on one clip.
struct SuiteRun {
  std::string clip;
  std::string group;
  std::string condition;   // "imu_only" or the vision preset ("none", "light", "heavy")
  int frames = 0;
  double mpjpe_mm = 0;            // 24 joints, root at the origin
  double pa_mpjpe_mm = 0;
  double angular_error_deg = 0;   // global rotations of the 24 joints
  double root_error_cm = 0;       // root position, no alignment (frame 0 known)
  double jitter_km_s3 = 0;        // of the prediction
  double subject_distance_m = 0;  // mean depth of the root in the camera frame
  // Mean pixel distance of the projected landmarks to the keypoints, over the landmarks the
  // refinement fits with confidence > 0.5 (refine::mean_reprojection_px); NaN without keypoints.
  double reprojection_px = 0;
  double refine_ms_per_frame = 0;  // refined conditions: the refinement's time per frame
  // By fusion::ConfidenceRegime (low, lerp, high): frames and the sum of their per-frame MPJPE (mm).
  std::array<int, fusion::kNumConfidenceRegimes> regime_frames{};
  std::array<double, fusion::kNumConfidenceRegimes> regime_mpjpe_sum_mm{};
  std::vector<OutputDifference> differences;  // one per SuiteOptions::compare entry (online runs)
};

struct SuiteResults {
  std::vector<SuiteRun> runs;              // clip-major in clip order, conditions in option order
  std::vector<std::string> groups;         // in order of first appearance
  std::vector<std::string> conditions;     // "imu_only" first, then the presets
};

// Per group and condition: the unweighted mean over clips (spec §9.2) of every sequence number.
// A regime's error weights each clip by the share of its frames in that regime (so when every frame
// of every clip is in one regime, that regime's error is the MPJPE); its share is the mean share.
struct SuiteSummary {
  std::string group;      // a group, or "mean" (the mean of the group means)
  std::string condition;
  int clips = 0;
  int frames = 0;
  double mpjpe_mm = 0, pa_mpjpe_mm = 0, angular_error_deg = 0, root_error_cm = 0, jitter_km_s3 = 0;
  double reprojection_px = 0;  // mean over the clips that have keypoints; NaN when none has
  std::array<int, fusion::kNumConfidenceRegimes> regime_frames{};       // frames of all clips
  std::array<double, fusion::kNumConfidenceRegimes> regime_share{};     // mean over clips of the frame share
  std::array<double, fusion::kNumConfidenceRegimes> regime_mpjpe_mm{};  // NaN where no frame ran
};

// Called after each finished clip with (clips done, clips total).
using SuiteProgress = std::function<void(int done, int total)>;

// Runs every clip under every condition. Clips shorter than kMinSuiteFrames or not at 60 fps are
// refused (robustcap::Error kValue naming the clip).
SuiteResults run_suite(const fusion::MethodWeights& weights, const body::BodyModel& body,
                       std::span<const SuiteClip> clips, const SuiteOptions& options,
                       const SuiteProgress& progress = {});

// One row per (group, condition), then the "mean" rows over groups.
std::vector<SuiteSummary> summarize_suite(const SuiteResults& results);

// Per group, condition and compared weights: the mean over clips of each clip's mean difference,
// and the worst clip's mean; then "mean" rows over the groups (of the group means; worst of all).
struct DifferenceSummary {
  std::string group;
  std::string condition;
  std::string name;
  int clips = 0;
  double joint_angle_deg = 0, worst_clip_joint_angle_deg = 0, max_joint_angle_deg = 0;
  double root_cm = 0, worst_clip_root_cm = 0, max_root_cm = 0;
};
std::vector<DifferenceSummary> summarize_differences(const SuiteResults& results);
std::string format_difference_tables(std::span<const DifferenceSummary> summary, bool markdown);

// The tables as text: one per group plus the mean, rows = conditions. `markdown` gives GitHub
// tables (for the model card), else aligned columns for a terminal.
std::string format_suite_tables(std::span<const SuiteSummary> summary, bool markdown);
// {"groups": [...], "conditions": [...], "summary": [...], "runs": [...]}, units in the key names.
// With differences, "differences" (the DifferenceSummary rows) and each run's "differences".
nlohmann::json suite_to_json(const SuiteResults& results, std::span<const SuiteSummary> summary);

}  // namespace robustcap::eval
