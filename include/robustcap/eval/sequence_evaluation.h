#pragma once
// One estimator result against its truth, as the report shows it: the metrics of spec §9.2 plus the
// confidence, contact, vision-failure episodes and posed joints of the 3D view. `robustcap eval`
// (from files) and `robustcap demo` (from memory) both build their SequenceReport here.
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/eval/metrics.h"
#include "robustcap/eval/report.h"
#include "robustcap/fusion/sequence_runner.h"

namespace robustcap::eval {

// The true motion of a sequence, camera frame.
struct TruthSequence {
  int frames = 0;
  double fps = 60.0;                  // frame rate of both motions (jitter)
  std::vector<Mat3f> gt_pose;         // frames * 24 local rotations, joint 0 camera_R_root
  std::vector<Vec3f> gt_tran;         // frames root joint positions, metres; empty when unknown
  std::vector<EpisodeMark> episodes;  // where vision was made to fail
};

struct SequenceEvaluationOptions {
  // Compute the root translation error (when both motions carry a translation). False for a moving
  // camera (3DPW, spec §9.2).
  bool evaluate_translation = true;
  std::string result_name = "prediction";  // names used in error messages
  std::string truth_name = "truth";
};

// Evaluates `result` (its p_camera_root, confidence and contact may be empty) against `truth`.
// Throws robustcap::Error(kShape) naming both when the frame counts differ, kValue for zero frames
// or a bad fps.
SequenceReport evaluate_result(const MetricsModel& model, std::string name, const fusion::SequenceResult& result,
                               const TruthSequence& truth, const SequenceEvaluationOptions& options = {});

}  // namespace robustcap::eval
