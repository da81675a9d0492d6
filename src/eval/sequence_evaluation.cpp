#include "robustcap/eval/sequence_evaluation.h"

#include <span>

#include "robustcap/base/error.h"

namespace robustcap::eval {

SequenceReport evaluate_result(const MetricsModel& model, std::string name, const fusion::SequenceResult& result,
                               const TruthSequence& truth, const SequenceEvaluationOptions& options) {
  const int T = result.frames;
  if (truth.frames != T)
    throw Error(ErrorKind::kShape, options.result_name + ": pose has " + std::to_string(T) + " frames but " +
                                       options.truth_name + ": gt_pose has " + std::to_string(truth.frames) +
                                       ": expected equal frame counts");
  const bool has_tran = !result.p_camera_root.empty() && !truth.gt_tran.empty();
  const bool evaluate_translation = options.evaluate_translation && has_tran;

  MetricsOptions metrics_options;
  metrics_options.fps = truth.fps;
  metrics_options.evaluate_translation = evaluate_translation;
  metrics_options.validate();

  const std::span<const Vec3f> no_tran;
  const MotionView predicted{result.pose, evaluate_translation ? std::span<const Vec3f>(result.p_camera_root) : no_tran, T};
  const MotionView true_motion{truth.gt_pose, evaluate_translation ? std::span<const Vec3f>(truth.gt_tran) : no_tran, T};

  SequenceReport report;
  report.name = std::move(name);
  report.fps = truth.fps;
  report.metrics = evaluate_sequence(model, predicted, true_motion, metrics_options, options.result_name, options.truth_name);
  report.confidence = result.confidence;
  report.contact = result.contact;
  report.episodes = truth.episodes;
  // The 3D view shows both in the camera frame (even when the translation error is not evaluated);
  // with no translation both stand at the origin.
  const MotionView view_pred{result.pose, has_tran ? std::span<const Vec3f>(result.p_camera_root) : no_tran, T};
  const MotionView view_true{truth.gt_pose, has_tran ? std::span<const Vec3f>(truth.gt_tran) : no_tran, T};
  report.predicted_joints = posed_joints(model.body(), view_pred);
  report.true_joints = posed_joints(model.body(), view_true);
  return report;
}

}  // namespace robustcap::eval
