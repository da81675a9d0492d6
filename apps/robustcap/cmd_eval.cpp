// robustcap eval: metrics of result files against the truth in sensor files (spec §9.2), as a
// table, JSON, SVG plots and one self-contained HTML report; or the authors' dataset protocol.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "command_registry.h"
#include "precision_option.h"
#include "refine_options.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/eval/dataset.h"
#include "robustcap/eval/metrics.h"
#include "robustcap/eval/report.h"
#include "robustcap/eval/sequence_evaluation.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/io/npy.h"

namespace robustcap::cli {
namespace {

namespace fs = std::filesystem;
using math::Mat3f;
using math::Vec3f;

struct EvalArgs {
  std::string input;
  std::string truth;
  std::string body;
  std::string regressor;
  std::string json;
  std::string report;
  std::string svg_dir;
  std::string dataset;
  std::string precision;
  std::string data;
  std::string weights;
  bool no_translation = false;
  bool refine = false;
  RefineArgs refine_args;
  int threads = 0;
  int batch = nn::kMaxStepBatch;
};

// A float32 [T, dims...] array by name, any numeric dtype accepted and converted.
std::vector<float> floats(const io::NpzFile& npz, const std::string& key, std::initializer_list<std::int64_t> dims) {
  return npz.at_shape(key, dims).to_f32(npz.source() + ": " + key);
}

std::vector<Mat3f> to_rotations(const std::vector<float>& v) {
  std::vector<Mat3f> out(v.size() / 9);
  for (std::size_t i = 0; i < out.size(); ++i)
    for (int k = 0; k < 9; ++k) out[i](k / 3, k % 3) = v[i * 9 + static_cast<std::size_t>(k)];
  return out;
}

std::vector<Vec3f> to_points(const std::vector<float>& v) {
  std::vector<Vec3f> out(v.size() / 3);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = Vec3f(v[i * 3], v[i * 3 + 1], v[i * 3 + 2]);
  return out;
}

void check_finite(const std::vector<float>& v, const std::string& what) {
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i]))
      throw Error(ErrorKind::kValue, what + ": element " + std::to_string(i) + ": expected a finite value, got " +
                                         std::to_string(v[i]));
  }
}

// One (result, truth) pair evaluated and ready for the report.
eval::SequenceReport evaluate_pair(const fs::path& result_path, const fs::path& truth_path, const eval::MetricsModel& model,
                                   bool evaluate_translation) {
  const io::NpzFile result = io::read_npz(result_path);
  const io::NpzFile truth = io::read_npz(truth_path);
  const std::string rs = result.source(), ts = truth.source();

  // The result file through the library's reader (the contract: pose and tran float32, rotations and
  // finite values checked); the truth's frame count must match it.
  fusion::SequenceResult predicted = fusion::read_result(result);
  const std::int64_t T = predicted.frames;
  // A file without confidence or contact has none to plot (the reader fills zeros).
  if (!result.contains("confidence")) predicted.confidence.clear();
  if (!result.contains("contact")) predicted.contact.clear();
  if (!truth.contains("gt_pose"))
    throw Error(ErrorKind::kMissing, ts + ": no array 'gt_pose' (expected the true pose [T,24,3,3]; "
                                          "sensor files written by `robustcap synth` carry it)");
  const io::NpyArray& gt_pose_a = truth.at_shape("gt_pose", {-1, 24, 3, 3});
  if (gt_pose_a.shape[0] != T)
    throw Error(ErrorKind::kShape, rs + ": pose has " + std::to_string(T) + " frames but " + ts + ": gt_pose has " +
                                       std::to_string(gt_pose_a.shape[0]) + ": expected equal frame counts");
  if (T == 0) throw Error(ErrorKind::kShape, rs + ": pose is [0,24,3,3], expected at least one frame");

  const auto gt_pose_v = gt_pose_a.to_f32(ts + ": gt_pose");
  check_finite(gt_pose_v, ts + ": gt_pose");

  eval::TruthSequence true_sequence;
  true_sequence.frames = static_cast<int>(T);
  true_sequence.gt_pose = to_rotations(gt_pose_v);
  if (truth.contains("gt_tran")) true_sequence.gt_tran = to_points(floats(truth, "gt_tran", {T, 3}));
  if (truth.contains("fps")) true_sequence.fps = truth.at("fps").scalar(ts + ": fps");
  if (const io::NpyArray* episodes = truth.find("episodes")) {
    const auto texts = episodes->to_strings(ts + ": episodes");
    for (std::size_t i = 0; i < texts.size(); ++i)
      true_sequence.episodes.push_back(eval::parse_episode_mark(texts[i], ts + ": episodes[" + std::to_string(i) + "]"));
  }

  eval::SequenceEvaluationOptions options;
  options.evaluate_translation = evaluate_translation;
  options.result_name = rs;
  options.truth_name = ts;
  return eval::evaluate_result(model, result_path.stem().string(), predicted, true_sequence, options);
}

std::vector<std::pair<fs::path, fs::path>> pair_files(const fs::path& results, const fs::path& truths) {
  if (!fs::is_directory(truths))
    throw Error(ErrorKind::kUsage, truths.string() + ": expected a directory of sensor files (the input " +
                                       results.string() + " is a directory), got a file");
  std::vector<std::pair<fs::path, fs::path>> pairs;
  for (const auto& entry : fs::directory_iterator(results)) {
    if (!entry.is_regular_file() || entry.path().extension() != ".npz") continue;
    const fs::path truth = truths / entry.path().filename();
    if (!fs::exists(truth))
      throw Error(ErrorKind::kMissing, entry.path().string() + ": no sensor file of the same name in " + truths.string() +
                                           " (expected " + truth.string() + ")");
    pairs.emplace_back(entry.path(), truth);
  }
  if (pairs.empty()) throw Error(ErrorKind::kMissing, results.string() + ": no .npz result files in the directory");
  std::sort(pairs.begin(), pairs.end());
  return pairs;
}

void write_outputs(const EvalArgs& args, const std::vector<eval::SequenceReport>& reports,
                   const std::vector<std::string>& notes) {
  std::vector<eval::SequenceMetrics> all;
  for (const auto& r : reports) all.push_back(r.metrics);
  const eval::SequenceMetrics mean = eval::mean_over_sequences(all);
  const eval::SequenceMetrics* mean_ptr = reports.size() > 1 ? &mean : nullptr;
  std::fputs(eval::format_metrics_table(reports, mean_ptr).c_str(), stdout);
  // The refined runs (eval --dataset --refine) as a table of their own, same sequences and order.
  std::vector<eval::SequenceReport> refined;
  std::vector<eval::SequenceMetrics> refined_all;
  for (const auto& r : reports) {
    if (!r.refined_metrics) continue;
    eval::SequenceReport copy;
    copy.name = r.name + " refined";
    copy.metrics = *r.refined_metrics;
    copy.fps = r.fps;
    refined.push_back(std::move(copy));
    refined_all.push_back(*r.refined_metrics);
  }
  const eval::SequenceMetrics refined_mean = refined.empty() ? eval::SequenceMetrics{} : eval::mean_over_sequences(refined_all);
  if (!refined.empty()) {
    std::printf("\nafter the offline refinement (spec 8):\n");
    std::fputs(eval::format_metrics_table(refined, refined.size() > 1 ? &refined_mean : nullptr).c_str(), stdout);
  }
  for (const auto& note : notes) std::printf("note: %s\n", note.c_str());

  if (!args.json.empty()) {
    nlohmann::json j = eval::report_to_json(reports, &mean);
    if (!refined.empty()) j["refined"] = eval::report_to_json(refined, &refined_mean);
    j["notes"] = notes;
    eval::write_text_file(args.json, j.dump(1) + "\n");
  }
  if (!args.svg_dir.empty()) {
    std::error_code ec;
    fs::create_directories(args.svg_dir, ec);
    if (ec) throw Error(ErrorKind::kIo, args.svg_dir + ": cannot create directory (" + ec.message() + ")");
    for (const auto& plot : eval::summary_plots(reports)) eval::write_text_file(fs::path(args.svg_dir) / plot.file_name, plot.svg);
    for (const auto& r : reports)
      for (const auto& plot : eval::sequence_plots(r)) eval::write_text_file(fs::path(args.svg_dir) / plot.file_name, plot.svg);
  }
  if (!args.report.empty()) {
    eval::ReportOptions options;
    options.notes = notes;
    eval::write_text_file(args.report, eval::render_html_report(reports, mean_ptr, options));
  }
}

int run(const EvalArgs& args) {
  if (!args.regressor.empty() && args.body.empty())
    throw Error(ErrorKind::kUsage, "--regressor needs --body (an SMPL .npz with a mesh to regress the keypoints from)");
  const body::BodyModel body =
      args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
  std::optional<eval::MetricsModel> model;
  if (!args.regressor.empty()) {
    const io::NpyArray reg = io::read_npy(args.regressor);
    if (reg.shape.size() != 2)
      throw Error(ErrorKind::kShape, args.regressor + ": regressor is " + reg.shape_text() + ", expected [17,6890]");
    model.emplace(body, reg.to_f32(args.regressor), reg.shape[0], reg.shape[1], args.regressor);
  } else {
    model.emplace(body);
  }

  std::vector<eval::SequenceReport> reports;
  std::vector<std::string> notes;
  if (args.refine && args.dataset.empty())
    throw Error(ErrorKind::kUsage, "--refine needs --dataset (refine one result with `robustcap refine`)");
  if (!args.precision.empty() && args.dataset.empty())
    throw Error(ErrorKind::kUsage, "--precision needs --dataset (a RESULT file was already computed; give --precision to `run`)");
  if (!args.dataset.empty()) {
    if (!args.input.empty() || !args.truth.empty())
      throw Error(ErrorKind::kUsage, "--dataset runs the estimator itself: give --data and --weights, not RESULT/--truth");
    if (args.data.empty() || args.weights.empty())
      throw Error(ErrorKind::kUsage, "--dataset needs --data DIR (holding test.pt, or test_occ.pt for 3dpw-occ) and --weights W");
    eval::DatasetOptions options;
    options.dataset = eval::parse_dataset_name(args.dataset);
    options.threads = args.threads;
    options.batch = args.batch;
    options.precision = nn::parse_precision(args.precision);
    std::optional<refine::PosePrior> prior;
    if (args.refine) {
      options.refine = refine_options(args.refine_args);
      prior = refine::load_pose_prior(args.refine_args.prior);
      options.prior = &*prior;
    }
    const eval::DatasetRun run = eval::run_dataset_protocol(args.data, args.weights, *model, options);
    reports = run.sequences;
    notes = run.notes;
  } else {
    if (args.input.empty()) throw Error(ErrorKind::kUsage, "give RESULT.npz (or a directory) and --truth, or --dataset");
    if (args.truth.empty()) throw Error(ErrorKind::kUsage, "--truth is required: the sensor file(s) holding gt_pose");
    if (fs::is_directory(args.input)) {
      for (const auto& [r, t] : pair_files(args.input, args.truth))
        reports.push_back(evaluate_pair(r, t, *model, !args.no_translation));
    } else {
      if (fs::is_directory(args.truth))
        throw Error(ErrorKind::kUsage, args.truth + ": expected a sensor file for the single result " + args.input +
                                           ", got a directory");
      reports.push_back(evaluate_pair(args.input, args.truth, *model, !args.no_translation));
    }
    if (args.no_translation) notes.emplace_back("translation error not evaluated (--no-translation)");
  }
  write_outputs(args, reports, notes);
  return 0;
}

const CommandRegistration registration("eval", 40, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<EvalArgs>();
  app.description(
      "Evaluate results against the truth (spec 9.2) and print a table: MPJPE, PA-MPJPE, PVE (with a mesh),\n"
      "SIP error and global angular error (deg), joint position error (cm, root aligned), jitter (km/s^3)\n"
      "and root translation error with alignment none / first frame / last frame (cm).\n"
      "  robustcap eval RESULT.npz --truth SENSORS.npz       one sequence\n"
      "  robustcap eval RESULTS_DIR --truth SENSORS_DIR      files paired by name, one row each plus the mean\n"
      "  robustcap eval --dataset aist --data DIR --weights W   the authors' protocol on their DIR/test.pt\n"
      "Results hold pose [T,24,3,3], tran [T,3], confidence [T], contact [T,2] (`robustcap run`); sensor\n"
      "files hold gt_pose [T,24,3,3], gt_tran [T,3], fps and optionally episodes (`robustcap synth`).");
  app.add_option("input", args->input, "Result file (.npz) or a directory of result files");
  app.add_option("--truth", args->truth, "Sensor file with gt_pose/gt_tran, or a directory of them (paired by file name)");
  app.add_option("--body", args->body,
                 "SMPL body (.npz, body-default.md section 2) both motions are put through; with a mesh PVE is "
                 "reported. Default: the built-in body (24 joints, no mesh)")
      ->check(CLI::ExistingFile);
  app.add_option("--regressor", args->regressor,
                 "Joint regressor .npy [17,6890] (SPIN's J_regressor_h36m): MPJPE/PA-MPJPE on its first 14 rows "
                 "(needs --body with a mesh). Default: the 24 joints")
      ->check(CLI::ExistingFile);
  app.add_option("--json", args->json, "Write every metric (per sequence, per frame, per joint) as JSON here");
  app.add_option("--report", args->report,
                 "Write one self-contained HTML report here (tables, plots, animated 3D view; opens offline)");
  app.add_option("--svg-dir", args->svg_dir, "Write the report's plots as standalone .svg files into this directory");
  app.add_flag("--no-translation", args->no_translation, "Do not evaluate the root translation error (moving camera)");
  app.add_option("--dataset", args->dataset,
                 "Run the authors' protocol (spec 9.1-9.2; with --refine also the offline refinement) on a preprocessed test set: "
                 "totalcapture, aist, 3dpw or 3dpw-occ; the authors' files as their preprocess.py writes them, or "
                 "robustcap's layout (docs/evaluation.md)");
  app.add_option("--data", args->data,
                 "With --dataset: directory holding test.pt (test_occ.pt for 3dpw-occ; not_aligned.txt for aist)")
      ->check(CLI::ExistingDirectory);
  app.add_option("--weights", args->weights, "With --dataset: method weights (.pt or .safetensors)")
      ->check(CLI::ExistingFile);
  add_precision_option(app, args->precision);
  app.add_flag("--refine", args->refine,
               "With --dataset: also run the offline refinement (spec 8, the authors' run_smplify=True) after the online "
               "pass, with each view's K; a second table, the refined skeleton and error curve in --report");
  add_refine_options(app, args->refine_args, /*with_K=*/false);
  app.add_option("--threads", args->threads,
                 "With --dataset: worker threads of the online pass, each stepping its own batch of entries (default: "
                 "all cores; the figures do not depend on it)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--batch", args->batch, "With --dataset: entries stepped in lockstep per thread")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  return [args] { return run(*args); };
});

}  // namespace
}  // namespace robustcap::cli
