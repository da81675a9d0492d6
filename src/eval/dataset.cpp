// The authors' evaluation protocol over their preprocessed test sets (spec §9.1-9.2), online pass.
#include "robustcap/eval/dataset.h"

#include <algorithm>
#include <fstream>
#include <map>

#include "robustcap/base/error.h"
#include "robustcap/eval/test_set.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"

namespace robustcap::eval {
namespace {

namespace fs = std::filesystem;

std::vector<std::string> read_lines(const fs::path& path) {
  std::vector<std::string> lines;
  std::ifstream f(path);
  if (!f) return lines;
  std::string line;
  while (std::getline(f, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
    if (!line.empty()) lines.push_back(line);
  }
  return lines;
}

std::string protocol_note(Dataset dataset) {
  switch (dataset) {
    case Dataset::kAist:
      return "AIST++: first_tran = true root of frame 0, first_frame false (evaluate_aist_ours); headline translation "
             "error: alignment 'none'; (sequence, view) pairs of not_aligned.txt excluded";
    case Dataset::kTotalCapture:
      return "TotalCapture: first_frame = true, no first_tran (root from rnn6, evaluate_tc_ours); headline translation "
             "error: alignment 'last'; sequences 2, 12, 42 excluded by their own index";
    case Dataset::k3dpw:
    case Dataset::k3dpwOcc:
      return "3DPW: first_tran = true root of frame 0, first_frame false (evaluate_pw3d_ours), gravity per frame, flat "
             "floor off; translation not evaluated";
  }
  return {};
}

}  // namespace

std::string_view to_string(Dataset dataset) noexcept {
  switch (dataset) {
    case Dataset::kTotalCapture: return "totalcapture";
    case Dataset::kAist: return "aist";
    case Dataset::k3dpw: return "3dpw";
    case Dataset::k3dpwOcc: return "3dpw-occ";
  }
  return "?";
}

Dataset parse_dataset_name(std::string_view name) {
  for (Dataset d : {Dataset::kTotalCapture, Dataset::kAist, Dataset::k3dpw, Dataset::k3dpwOcc}) {
    if (name == to_string(d)) return d;
  }
  throw Error(ErrorKind::kUsage, "--dataset: expected totalcapture, aist, 3dpw or 3dpw-occ, got '" + std::string(name) + "'");
}

std::string_view to_string(FirstFrameRule rule) noexcept {
  switch (rule) {
    case FirstFrameRule::kFirstFrame: return "first_frame";
    case FirstFrameRule::kFirstTran: return "first_tran";
  }
  return "?";
}

DatasetProtocol protocol_of(Dataset dataset) noexcept {
  DatasetProtocol p;
  switch (dataset) {
    case Dataset::kTotalCapture:
      p.first_frame_rule = FirstFrameRule::kFirstFrame;
      p.translation_alignment = TranslationAlignment::kLastFrame;
      break;
    case Dataset::kAist:
      break;
    case Dataset::k3dpw:
    case Dataset::k3dpwOcc:
      p.use_flat_floor = false;
      p.gravity_per_frame = true;
      p.evaluate_translation = false;
      p.normalised_keypoints = false;
      break;
  }
  return p;
}

bool is_totalcapture_excluded(int sequence_index) noexcept {
  return std::find(kTotalCaptureExcludedSequences.begin(), kTotalCaptureExcludedSequences.end(), sequence_index) !=
         kTotalCaptureExcludedSequences.end();
}

std::optional<int> totalcapture_sequence_index(int position, int count) noexcept {
  constexpr int kKept = kTotalCaptureSequences - static_cast<int>(kTotalCaptureExcludedSequences.size());
  if (position < 0 || position >= count) return std::nullopt;
  if (count == kTotalCaptureSequences) return position;
  if (count != kKept) return std::nullopt;
  int kept = -1;
  for (int s = 0; s < kTotalCaptureSequences; ++s) {
    if (!is_totalcapture_excluded(s) && ++kept == position) return s;
  }
  return std::nullopt;
}

fs::path test_set_path(const fs::path& data_dir, Dataset dataset) {
  if (dataset == Dataset::k3dpwOcc && fs::exists(data_dir / "test_occ.pt")) return data_dir / "test_occ.pt";
  return data_dir / "test.pt";
}

void DatasetOptions::validate() const {
  if (max_entries < 0)
    throw Error(ErrorKind::kValue, "dataset options: max_entries is " + std::to_string(max_entries) + ", expected >= 0");
  if (refine && !prior) throw Error(ErrorKind::kValue, "dataset options: refine is set, expected a pose prior, got none");
  if (refine) refine->validate();
}

DatasetRun run_dataset_protocol(const fs::path& data_dir, const fs::path& weights_path, const MetricsModel& model,
                                const DatasetOptions& options) {
  options.validate();
  const fs::path test_pt = test_set_path(data_dir, options.dataset);
  if (!fs::exists(test_pt))
    throw Error(ErrorKind::kIo, test_pt.string() + ": no such file (expected the preprocessed test set" +
                                    (options.dataset == Dataset::k3dpwOcc ? ", test_occ.pt or test.pt)" : ")"));
  std::vector<std::string> not_aligned;
  if (options.dataset == Dataset::kAist) not_aligned = read_lines(data_dir / "not_aligned.txt");
  const TestSet set = read_test_set(test_pt, options.dataset, not_aligned);

  const DatasetProtocol protocol = protocol_of(options.dataset);
  const fusion::MethodWeights weights = fusion::MethodWeights::load(weights_path);
  fusion::EstimatorOptions estimator_options;
  estimator_options.use_flat_floor = protocol.use_flat_floor;
  fusion::Estimator estimator(weights, model.body(), estimator_options);

  DatasetRun run;
  run.notes.push_back("dataset " + std::string(to_string(options.dataset)) +
                      (options.refine ? ": online pass, then the offline refinement of spec 8 (rows 'refined')"
                                      : ": online pass only; the paper's final numbers include the offline refinement "
                                        "of spec 8 (--refine)"));
  run.notes.push_back(set.source() + ": " + std::string(to_string(set.layout())) + " layout, " +
                      std::to_string(set.num_sequences()) + " sequences, " + std::to_string(set.entries().size()) +
                      " (sequence, view) entries");
  run.notes.push_back(protocol_note(options.dataset));

  fusion::SensorFrame frame;
  fusion::FrameOptions frame_options;
  fusion::Estimate estimate;
  std::map<std::string, int> excluded_by;
  int evaluated = 0;
  for (std::size_t k = 0; k < set.entries().size(); ++k) {
    const TestEntryInfo& info = set.entries()[k];
    if (info.excluded()) {
      ++run.excluded;
      ++excluded_by[info.excluded_by.substr(0, info.excluded_by.find(" ("))];
      continue;
    }
    if (options.max_entries > 0 && evaluated >= options.max_entries) break;
    ++evaluated;
    const TestEntry e = set.load(k);
    const auto frames = static_cast<std::size_t>(info.frames);
    estimator.reset();
    estimator.set_gravity(e.gravity.front());
    std::vector<Mat3f> pose(frames * body::kNumJoints);
    std::vector<Vec3f> tran(frames);
    SequenceReport report;
    report.name = info.name;
    report.confidence.resize(frames);
    report.contact.resize(frames);
    for (std::size_t t = 0; t < frames; ++t) {
      for (std::size_t n = 0; n < 33; ++n)
        for (std::size_t d = 0; d < 3; ++d) frame.kp2d[n][d] = e.kp2d[(t * 33 + n) * 3 + d];
      for (std::size_t i = 0; i < 6; ++i) {
        frame.acc_camera[i] = e.acc[t * 6 + i];
        frame.R_camera_bone[i] = e.ori[t * 6 + i];
      }
      if (e.gravity.size() > 1) estimator.set_gravity(e.gravity[t]);
      // The first frame as the authors' evaluate.py passes it: TotalCapture first_frame, the others the
      // true root only (first_frame would also force the visual branch and an extra rnn6 step).
      frame_options.first_frame = t == 0 && protocol.first_frame_rule == FirstFrameRule::kFirstFrame;
      frame_options.first_tran = std::nullopt;
      if (t == 0 && protocol.first_frame_rule == FirstFrameRule::kFirstTran) frame_options.first_tran = e.tran[0];
      const Status status = estimator.step(frame, frame_options, estimate);
      if (!status.ok())
        throw Error(status.kind(), set.source() + ": " + info.name + ": frame " + std::to_string(t) + ": " +
                                       std::string(status.message()));
      for (std::size_t j = 0; j < body::kNumJoints; ++j) pose[t * body::kNumJoints + j] = estimate.local_rotations[j];
      tran[t] = estimate.p_camera_root;
      report.confidence[t] = static_cast<float>(estimate.confidence);
      report.contact[t] = {estimate.contact[0], estimate.contact[1]};
    }
    MetricsOptions metrics_options;
    metrics_options.evaluate_translation = protocol.evaluate_translation;
    const MotionView predicted{pose, tran, info.frames};
    const MotionView truth{e.pose, e.tran, info.frames};
    report.metrics = evaluate_sequence(model, predicted, truth, metrics_options, info.name + " (estimate)",
                                       info.name + " (truth)");
    report.predicted_joints = posed_joints(model.body(), predicted);
    report.true_joints = posed_joints(model.body(), truth);
    if (options.refine) {
      fusion::SequenceResult online;
      online.frames = info.frames;
      online.pose = std::move(pose);
      online.p_camera_root = std::move(tran);
      std::vector<float> imu_ori(frames * 6 * 9);
      for (std::size_t s = 0; s < frames * 6; ++s)
        for (int k = 0; k < 9; ++k) imu_ori[s * 9 + static_cast<std::size_t>(k)] = e.ori[s](k / 3, k % 3);
      refine::RefineInputs inputs;
      inputs.source = set.source() + ": " + info.name;
      inputs.frames = info.frames;
      inputs.kp2d = e.kp2d;
      inputs.imu_ori = imu_ori;
      inputs.K = e.K.cast<double>();
      const fusion::SequenceResult refined = refine::refine_sequence(model.body(), *options.prior, inputs, online, *options.refine);
      const MotionView refined_view{refined.pose, refined.p_camera_root, info.frames};
      report.refined_metrics = evaluate_sequence(model, refined_view, truth, metrics_options, info.name + " (refined)",
                                                 info.name + " (truth)");
      report.refined_joints = posed_joints(model.body(), refined_view);
    }
    run.sequences.push_back(std::move(report));
  }
  if (run.excluded > 0) {
    std::string note = std::to_string(run.excluded) + " entries excluded";
    const char* separator = ": ";
    for (const auto& [why, count] : excluded_by) {
      note.append(separator).append(std::to_string(count)).append(" by ").append(why);
      separator = "; ";
    }
    run.notes.push_back(note);
  }
  if (run.sequences.empty()) throw Error(ErrorKind::kValue, test_pt.string() + ": no entries left to evaluate");
  return run;
}

}  // namespace robustcap::eval
