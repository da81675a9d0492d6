// robustcap demo: the whole system in one command on a bundled CMU clip the default model was not
// trained on. Synthesises the six IMUs and the 2D keypoints of a fixed camera in front of the
// subject with a vision failure in the middle, runs the estimator with vision (fusion) and without
// (IMU only), prints the metrics of both against the truth and writes the result, a BVH, the sensor
// file and the HTML report.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "command_registry.h"
#include "default_model.h"
#include "origin_option.h"
#include "precision_option.h"
#include "refine_options.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/eval/metrics.h"
#include "robustcap/eval/report.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/eval/sequence_evaluation.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/io/npy.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"
#include "robustcap/synth/camera.h"
#include "robustcap/synth/imu_synthesis.h"
#include "robustcap/synth/sensor_synthesis.h"
#include "robustcap/synth/vision_failure.h"

namespace robustcap::cli {
namespace {

namespace fs = std::filesystem;
using math::Mat3f;
using math::Vec3f;
using Clock = std::chrono::steady_clock;

constexpr int kMinFrames = 60;                // one second: room for the failure episodes

struct DemoArgs {
  std::string output = "demo-output";
  std::string clip = "data/cmu/131_03.bvh";
  std::string weights = kDefaultModel;
  std::string data_dir;
  std::uint64_t seed = 7;
  int frames = 0;
  std::string origin;
  std::string precision;
  bool quiet = false;
  bool refine = false;
  RefineArgs refine_args;
};

// Bundled files are found from the source tree (or --data-dir), so the demo works from any
// working directory; absolute paths are used as given.
fs::path resolve(const fs::path& root, const std::string& path) {
  const fs::path p(path);
  return p.is_absolute() ? p : root / p;
}

// The vision failure in the middle of the clip: one arm occluded, then both legs as well (the
// confidence falls through the lerp band), then the detector loses the person for a short stretch
// (confidence 0, IMU only). Before and after, the camera sees everything.
std::vector<synth::FailureEpisode> demo_episodes(int frames) {
  const auto at = [frames](double fraction) { return static_cast<int>(std::lround(fraction * frames)); };
  using synth::BodyPart;
  using synth::FailureKind;
  return {
      {FailureKind::kOcclude, BodyPart::kLeftArm, at(0.35), at(0.55)},
      {FailureKind::kOcclude, BodyPart::kLeftLeg, at(0.42), at(0.55)},
      {FailureKind::kOcclude, BodyPart::kRightLeg, at(0.42), at(0.55)},
      {FailureKind::kLost, BodyPart::kHead, at(0.55), at(0.63)},
  };
}

eval::TruthSequence truth_of(const synth::SensorSequence& sensors) {
  eval::TruthSequence truth;
  truth.frames = sensors.frames;
  truth.fps = sensors.fps;
  truth.gt_pose = sensors.gt_pose;
  truth.gt_tran = sensors.gt_tran;
  for (const auto& e : sensors.episodes) {
    const std::string text = synth::to_string(e);
    truth.episodes.push_back(eval::parse_episode_mark(text, "demo episode"));
  }
  return truth;
}

void print_regimes(const char* name, const fusion::SequenceResult& result) {
  const auto counts = result.regime_counts();
  std::printf("  %-9s high (c >= 0.8, vision joints) %4d   lerp %4d   low (IMU only) %4d   of %d frames\n", name,
              counts[static_cast<int>(fusion::ConfidenceRegime::kHigh)],
              counts[static_cast<int>(fusion::ConfidenceRegime::kLerp)],
              counts[static_cast<int>(fusion::ConfidenceRegime::kLow)], result.frames);
}

double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

int run_demo(const DemoArgs& args) {
  const auto start = Clock::now();
  const fs::path root = args.data_dir.empty() ? data_root() : fs::path(args.data_dir);
  const fs::path clip_path = resolve(root, args.clip);
  const fs::path weights_path = resolve(root, args.weights);
  if (!fs::is_regular_file(clip_path))
    throw Error(ErrorKind::kIo, clip_path.string() + ": no such file (expected a bundled motion clip; --clip or --data-dir)");
  if (!fs::is_regular_file(weights_path))
    throw Error(ErrorKind::kIo, weights_path.string() +
                                    ": no such file (expected the bundled model, written by scripts/train_default_model.sh; "
                                    "give --weights W or --data-dir)");

  const body::BodyModel body = body::BodyModel::default_body();
  const fusion::MethodWeights weights = load_weights(weights_path, args.precision);
  const refine::RefineOptions refine_options = args.refine ? cli::refine_options(args.refine_args) : refine::RefineOptions{};
  const std::optional<refine::PosePrior> prior =
      args.refine ? std::optional(refine::load_pose_prior(args.refine_args.prior)) : std::nullopt;

  // The clip at the networks' rate, optionally cut short.
  motion::Motion clip = motion::load_motion(clip_path, body);
  if (std::abs(clip.fps - fusion::kNetworkFps) > 1e-6) clip = motion::resample(clip, fusion::kNetworkFps);
  if (args.frames > 0) {
    if (args.frames > clip.frames())
      throw Error(ErrorKind::kValue, "--frames: expected at most " + std::to_string(clip.frames()) + " (the frames of " +
                                         clip_path.string() + " at 60 fps), got " + std::to_string(args.frames));
    clip.local_rotations.resize(static_cast<std::size_t>(args.frames) * body::kNumJoints);
    clip.root_positions.resize(static_cast<std::size_t>(args.frames));
  }
  if (clip.frames() < kMinFrames)
    throw Error(ErrorKind::kValue, clip_path.string() + ": expected at least " + std::to_string(kMinFrames) +
                                       " frames at 60 fps (room for the vision failure), got " +
                                       std::to_string(clip.frames()));

  // Sensors: a fixed camera in front of the subject and the failure in the middle.
  synth::PosedSequence posed;
  synth::pose_sequence(body, clip, posed);
  // The camera of a webcam set-up: level, in front of the subject (synth::framing_camera).
  const synth::Camera camera = synth::framing_camera(posed.joints, clip.frame_rotations(0)[0]);
  const std::vector<synth::FailureEpisode> episodes = demo_episodes(clip.frames());
  synth::SensorSynthesisOptions synthesis;
  synthesis.validate();
  std::mt19937_64 rng(args.seed);
  synth::SensorSequence sensors;
  synth::synthesize_sensors(body, clip, camera, episodes, nullptr, synthesis, rng, sensors);
  sensors.seed = args.seed;

  std::error_code ec;
  const fs::path out(args.output);
  fs::create_directories(out, ec);
  if (ec) throw Error(ErrorKind::kIo, out.string() + ": cannot create directory (" + ec.message() + ")");
  const io::NpzFile sensor_npz = synth::to_sensor_npz(sensors);
  io::write_npz(out / "sensors.npz", sensor_npz);

  // The estimator reads the sensor file's arrays exactly as `robustcap run` would.
  fusion::SensorRecording recording = fusion::read_sensor_recording(sensor_npz);
  recording.source = (out / "sensors.npz").string();
  fusion::EstimatorOptions options;
  if (recording.gravity) options.camera_gravity = *recording.gravity;
  fusion::SequenceResult fused, imu_only;
  {
    fusion::Estimator estimator(weights, body, options);
    const auto t0 = Clock::now();
    fusion::run_sequence(estimator, recording, fused);
    if (!args.quiet)
      std::printf("demo: fusion   %d frames, %.3f ms/frame\n", fused.frames, 1e3 * seconds_since(t0) / fused.frames);
  }
  {
    fusion::SensorRecording no_vision = recording;
    fusion::disable_vision(no_vision);
    fusion::Estimator estimator(weights, body, options);
    const auto t0 = Clock::now();
    fusion::run_sequence(estimator, no_vision, imu_only);
    if (!args.quiet)
      std::printf("demo: IMU only %d frames, %.3f ms/frame\n", imu_only.frames, 1e3 * seconds_since(t0) / imu_only.frames);
  }

  // The offline refinement of the fused run (spec §8), with the synthetic camera's K.
  fusion::SequenceResult refined;
  refine::RefineReport refine_report;
  if (args.refine) {
    const refine::RefineInputs inputs = refine::inputs_of(recording, camera.K.cast<double>(), recording.source);
    refined = refine_with_progress(body, *prior, inputs, fused, refine_options, refine_report, !args.quiet);
    if (!args.quiet)
      std::printf("demo: refined  %d frames, %.2f ms/frame\n", refined.frames, 1e3 * refine_report.seconds / refined.frames);
  }

  // Metrics of both against the truth, on the 24 joints of the built-in body.
  const eval::MetricsModel model(body);
  const eval::TruthSequence truth = truth_of(sensors);
  eval::SequenceEvaluationOptions evaluation;
  evaluation.truth_name = recording.source;
  evaluation.result_name = "fusion";
  std::vector<eval::SequenceReport> reports;
  reports.push_back(eval::evaluate_result(model, "fusion", fused, truth, evaluation));
  evaluation.result_name = "imu_only";
  reports.push_back(eval::evaluate_result(model, "imu_only", imu_only, truth, evaluation));
  std::vector<eval::SequenceReport> table = reports;  // the printed table: refined as its own row
  if (args.refine) {
    evaluation.result_name = "fusion_refined";
    eval::SequenceReport r = eval::evaluate_result(model, "fusion_refined", refined, truth, evaluation);
    reports[0].refined_metrics = r.metrics;
    reports[0].refined_joints = r.predicted_joints;
    table.insert(table.begin() + 1, std::move(r));
  }

  fusion::write_result_file(out / "result.npz", fused);
  fusion::write_result_file(out / "result_imu_only.npz", imu_only);
  const eval::ResultMotionOptions frame{.origin = output_origin(args.origin), .camera_gravity = options.camera_gravity};
  motion::save_motion(out / "result.bvh", eval::result_to_motion(fused, body, frame), body);
  if (args.refine) {
    fusion::write_result_file(out / "result_refined.npz", refined);
    motion::save_motion(out / "result_refined.bvh", eval::result_to_motion(refined, body, frame), body);
  }
  nlohmann::json metrics = eval::report_to_json(table, nullptr);
  for (std::size_t i = 0; i < table.size(); ++i) {
    const fusion::SequenceResult& result = table[i].name == "imu_only" ? imu_only : table[i].name == "fusion" ? fused : refined;
    const auto counts = result.regime_counts();
    metrics["sequences"][i]["regime_frames"] = {{"high", counts[static_cast<int>(fusion::ConfidenceRegime::kHigh)]},
                                                {"lerp", counts[static_cast<int>(fusion::ConfidenceRegime::kLerp)]},
                                                {"low", counts[static_cast<int>(fusion::ConfidenceRegime::kLow)]}};
  }
  eval::write_text_file(out / "metrics.json", metrics.dump(1) + "\n");
  const fs::path plots = out / "plots";
  fs::create_directories(plots, ec);
  if (ec) throw Error(ErrorKind::kIo, plots.string() + ": cannot create directory (" + ec.message() + ")");
  for (const auto& r : reports)
    for (const auto& plot : eval::sequence_plots(r)) eval::write_text_file(plots / plot.file_name, plot.svg);
  for (const auto& plot : eval::summary_plots(reports)) eval::write_text_file(plots / plot.file_name, plot.svg);

  std::string episode_text;
  for (const auto& e : episodes) episode_text += (episode_text.empty() ? "" : ", ") + synth::to_string(e);
  const std::string what = clip_path.filename().string() + " (" + std::to_string(clip.frames()) +
                           " frames at 60 fps), seed " + std::to_string(args.seed) + ", weights " +
                           weights_path.filename().string() +
                           (weights.precision() == nn::Precision::kFp32 ? "" : " (" + precision_name(weights) + ")");
  bool wrote_report = false;
  if (eval::report_has_three_js()) {
    eval::ReportOptions report_options;
    report_options.title = "robustcap demo";
    report_options.notes = {what, "vision failures: " + episode_text,
                            "fusion: camera + IMUs; imu_only: the same run with every keypoint confidence 0"};
    if (args.refine)
      report_options.notes.push_back("fusion refined: the fusion run after the offline refinement (spec 8), in green");
    eval::write_text_file(out / "report.html", eval::render_html_report(reports, nullptr, report_options));
    wrote_report = true;
  }

  if (!args.quiet) {
    std::printf("\ndemo: %s\n", what.c_str());
    std::printf("demo: vision failures: %s\n\n", episode_text.c_str());
    std::fputs(eval::format_metrics_table(table, nullptr).c_str(), stdout);
    if (args.refine) std::printf("\nrefinement (spec 8), cost per term:\n%s", format_refine_report(refine_report).c_str());
    std::printf("\nconfidence regimes (spec 5.4 steps 5-6):\n");
    print_regimes("fusion", fused);
    print_regimes("imu_only", imu_only);
    std::printf("\ndemo: wrote to %s:\n", fs::absolute(out).lexically_normal().string().c_str());
    std::printf("  result.npz           fused motion (pose [T,24,3,3], tran [T,3], confidence [T], contact [T,2])\n");
    std::printf("  result_imu_only.npz  the same without vision\n");
    if (args.refine)
      std::printf("  result_refined.npz   the fused motion after the offline refinement; result_refined.bvh as BVH\n");
    std::printf("  result.bvh           fused motion as a 24-joint BVH, Y-up, on the floor at the origin (opens in Blender)\n");
    std::printf("  sensors.npz          the synthesised sensor file with the truth (robustcap run / eval read it)\n");
    if (wrote_report)
      std::printf("  report.html          metrics, plots and a 3D view of fusion and IMU only against the truth\n");
    else
      std::printf("  (no report.html: this build has no three.js; run scripts/setup.sh, which installs web/node_modules)\n");
    std::printf("  metrics.json         every metric per sequence, frame and joint, and the regime counts\n");
    std::printf("  plots/               the report's plots as SVG\n");
    std::printf("demo: finished in %.1f s\n", seconds_since(start));
  }
  return 0;
}

const CommandRegistration registration("demo", 5, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<DemoArgs>();
  app.description(
      "The whole system on a bundled CMU clip the default model was not trained on: synthesise six IMUs and\n"
      "the 2D keypoints of a fixed camera in front of the subject, with a vision failure in the middle\n"
      "(occlusions, then the person lost), run the estimator with vision (fusion) and without (IMU only),\n"
      "print the metrics of both against the truth (MPJPE / PA-MPJPE on the 24 joints, SIP and angular\n"
      "error, joint position and root translation error, jitter) and how many frames ran in each confidence\n"
      "regime, and write result.npz, result_imu_only.npz, result.bvh, sensors.npz, metrics.json,\n"
      "report.html and plots/ (the report's plots as SVG) to the output directory, and say where.");
  app.add_option("-o,--output", args->output, "Output directory (created if missing)")->capture_default_str();
  app.add_option("--clip", args->clip,
                 "Motion clip (.bvh, .amc or AMASS .npz), relative to the data directory unless absolute; resampled "
                 "to 60 fps")
      ->capture_default_str();
  app.add_option("--weights", args->weights,
                 "Method weights (.safetensors or the authors' .pt), relative to the data directory unless absolute")
      ->capture_default_str();
  add_precision_option(app, args->precision);
  app.add_option("--data-dir", args->data_dir,
                 "Directory the relative --clip and --weights paths start from (default: $ROBUSTCAP_DATA_DIR, "
                 "else an installed share/robustcap beside the binary, else the source tree; now " +
                     data_root().string() + ")");
  app.add_option("--seed", args->seed, "Seed of the keypoint confidences and noise; the same seed gives the same run")
      ->capture_default_str();
  app.add_option("--frames", args->frames,
                 "Use only the first N frames of the clip at 60 fps (0 = all; at least 60), e.g. for a quick check")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  add_origin_option(app, args->origin);
  app.add_flag("--refine", args->refine,
               "Also refine the fused run offline (spec 8, docs/refinement.md): result_refined.npz/.bvh, a row in the "
               "table and the refined skeleton and error curve in the report");
  add_refine_options(app, args->refine_args, /*with_K=*/false);
  app.add_flag("-q,--quiet", args->quiet, "Print nothing on success");
  return [args] { return run_demo(*args); };
});

}  // namespace
}  // namespace robustcap::cli
