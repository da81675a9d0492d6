// The authors' evaluation protocol over their preprocessed test sets (spec §9.1-9.2), online pass.
#include "robustcap/eval/dataset.h"

#include <algorithm>
#include <fstream>
#include <map>

#include "robustcap/base/error.h"
#include "robustcap/eval/test_set.h"
#include "robustcap/fusion/batch_runner.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sequence_runner.h"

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

// An entry as the estimator's input: its frames, its gravity (per frame for a moving camera) and
// the first frame as the authors' evaluate.py passes it: TotalCapture first_frame, the others the
// true root only (first_frame would also force the visual branch and an extra rnn6 step).
fusion::SensorRecording to_recording(const TestEntry& e, const TestEntryInfo& info, const std::string& set_source,
                                     const DatasetProtocol& protocol) {
  const auto frames = static_cast<std::size_t>(info.frames);
  fusion::SensorRecording r;
  r.source = set_source + ": " + info.name;
  r.frames = info.frames;
  r.imu_ori.resize(frames * body::kNumImus * 9);
  r.imu_acc.resize(frames * body::kNumImus * 3);
  for (std::size_t s = 0; s < frames * body::kNumImus; ++s) {
    for (int k = 0; k < 9; ++k) r.imu_ori[s * 9 + static_cast<std::size_t>(k)] = e.ori[s](k / 3, k % 3);
    for (int d = 0; d < 3; ++d) r.imu_acc[s * 3 + static_cast<std::size_t>(d)] = e.acc[s][d];
  }
  r.kp2d = e.kp2d;
  if (e.gravity.size() > 1) r.gravity_per_frame = e.gravity;
  else r.gravity = e.gravity.front();
  r.first_frame = protocol.first_frame_rule == FirstFrameRule::kFirstFrame;
  if (protocol.first_frame_rule == FirstFrameRule::kFirstTran) r.first_tran = e.tran.front();
  return r;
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
  if (threads < 0) throw Error(ErrorKind::kValue, "dataset options: threads is " + std::to_string(threads) + ", expected >= 0");
  if (batch < 1) throw Error(ErrorKind::kValue, "dataset options: batch is " + std::to_string(batch) + ", expected >= 1");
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
  const fusion::MethodWeights loaded = fusion::MethodWeights::load(weights_path);
  const fusion::MethodWeights weights = loaded.with_precision(options.precision.value_or(loaded.stored_precision()));
  fusion::EstimatorOptions estimator_options;
  estimator_options.use_flat_floor = protocol.use_flat_floor;

  DatasetRun run;
  run.notes.push_back("dataset " + std::string(to_string(options.dataset)) +
                      (options.refine ? ": online pass, then the offline refinement of spec 8 (rows 'refined')"
                                      : ": online pass only; the paper's final numbers include the offline refinement "
                                        "of spec 8 (--refine)"));
  run.notes.push_back(set.source() + ": " + std::string(to_string(set.layout())) + " layout, " +
                      std::to_string(set.num_sequences()) + " sequences, " + std::to_string(set.entries().size()) +
                      " (sequence, view) entries");
  run.notes.push_back(protocol_note(options.dataset));

  std::map<std::string, int> excluded_by;
  std::vector<std::size_t> chosen;  // the entries evaluated, in file order
  for (std::size_t k = 0; k < set.entries().size(); ++k) {
    const TestEntryInfo& info = set.entries()[k];
    if (info.excluded()) {
      ++run.excluded;
      ++excluded_by[info.excluded_by.substr(0, info.excluded_by.find(" ("))];
      continue;
    }
    if (options.max_entries > 0 && static_cast<int>(chosen.size()) >= options.max_entries) break;
    chosen.push_back(k);
  }

  // The online pass over every chosen entry in lockstep batches; then each is evaluated in order.
  std::vector<fusion::SequenceResult> online_results(chosen.size());
  std::optional<fusion::SequenceFailure> first_failure;
  fusion::BatchSequences sequences;
  sequences.count = static_cast<int>(chosen.size());
  sequences.load = [&](int i) {
    const std::size_t k = chosen[static_cast<std::size_t>(i)];
    return to_recording(set.load(k), set.entries()[k], set.source(), protocol);
  };
  sequences.done = [&](int i, fusion::SequenceResult& result) {
    online_results[static_cast<std::size_t>(i)] = std::move(result);
  };
  sequences.failed = [&](const fusion::SequenceFailure& f) {
    if (!first_failure || f.index < first_failure->index) first_failure = f;
  };
  fusion::BatchRunOptions batch_options;
  batch_options.threads = options.threads;
  batch_options.batch = options.batch;
  fusion::run_sequences(weights, model.body(), estimator_options, sequences, batch_options);
  // The first entry in file order that failed, as the one-at-a-time run would have stopped at it.
  if (first_failure) throw Error(first_failure->kind, first_failure->message);

  for (std::size_t i = 0; i < chosen.size(); ++i) {
    const TestEntryInfo& info = set.entries()[chosen[i]];
    const TestEntry e = set.load(chosen[i]);
    const fusion::SequenceResult& online = online_results[i];
    SequenceReport report;
    report.name = info.name;
    report.confidence = online.confidence;
    report.contact = online.contact;
    MetricsOptions metrics_options;
    metrics_options.evaluate_translation = protocol.evaluate_translation;
    const MotionView predicted{online.pose, online.p_camera_root, info.frames};
    const MotionView truth{e.pose, e.tran, info.frames};
    report.metrics = evaluate_sequence(model, predicted, truth, metrics_options, info.name + " (estimate)",
                                       info.name + " (truth)");
    report.predicted_joints = posed_joints(model.body(), predicted);
    report.true_joints = posed_joints(model.body(), truth);
    if (options.refine) {
      const fusion::SensorRecording recording = to_recording(e, info, set.source(), protocol);
      const refine::RefineInputs inputs = refine::inputs_of(recording, e.K.cast<double>(), set.source() + ": " + info.name);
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
