// robustcap run: the online estimator over a recorded sensor file (docs/architecture.md contracts).
#include <chrono>
#include <cstdio>
#include <algorithm>
#include <memory>
#include <optional>
#include <string>

#include "command_registry.h"
#include "default_model.h"
#include "origin_option.h"
#include "refine_options.h"
#include "robustcap/body/body_model.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/motion/motion_file.h"

namespace robustcap::cli {
namespace {

constexpr int kProgressEvery = 600;  // frames between progress lines (10 s of data)

struct RunArgs {
  std::string sensors;
  std::string weights;
  std::string body;
  std::string output;
  std::string bvh;
  std::string origin;
  bool reproj = false;
  bool live = false;
  bool no_floor = false;
  bool no_vision = false;
  bool quiet = false;
  bool refine = false;
  std::string online_output;
  RefineArgs refine_args;
};

int run(const RunArgs& args) {
  const io::NpzFile sensor_file = io::read_npz(args.sensors);
  fusion::SensorRecording recording = fusion::read_sensor_recording(sensor_file);
  if (args.no_vision) fusion::disable_vision(recording);
  // Everything --refine needs is checked before the online pass runs.
  const refine::RefineOptions refine_options = args.refine ? cli::refine_options(args.refine_args) : refine::RefineOptions{};
  const std::optional<refine::RefineInputs> refine_inputs =
      args.refine ? std::optional(cli::refine_inputs(args.refine_args, sensor_file, recording)) : std::nullopt;
  const std::optional<refine::PosePrior> prior =
      args.refine ? std::optional(refine::load_pose_prior(args.refine_args.prior)) : std::nullopt;

  fusion::EstimatorOptions options = args.live ? fusion::EstimatorOptions::live_values() : fusion::EstimatorOptions{};
  options.use_reprojection = args.reproj;
  options.use_flat_floor = !args.no_floor;
  if (recording.gravity) options.camera_gravity = *recording.gravity;
  const fusion::MethodWeights weights = fusion::MethodWeights::load(args.weights);
  const body::BodyModel body =
      args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
  fusion::Estimator estimator(weights, body, options);

  const int T = recording.frames;
  fusion::SequenceProgress progress;
  progress.every_frames = kProgressEvery;
  if (!args.quiet && T > kProgressEvery)
    progress.report = [](int done, int total) {
      std::fprintf(stderr, "run: frame %d/%d (%.0f%%)\n", done, total, 100.0 * done / total);
    };
  fusion::SequenceResult result;
  const auto start = std::chrono::steady_clock::now();
  fusion::run_sequence(estimator, recording, result, progress);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  refine::RefineReport report;
  if (args.refine) {
    if (!args.online_output.empty()) fusion::write_result_file(args.online_output, result);
    result = refine_with_progress(body, *prior, *refine_inputs, result, refine_options, report, !args.quiet);
  }
  fusion::write_result_file(args.output, result);
  if (!args.bvh.empty()) {
    const eval::ResultMotionOptions frame{.origin = output_origin(args.origin), .camera_gravity = options.camera_gravity};
    motion::save_motion(args.bvh, eval::result_to_motion(result, body, frame), body);
  }
  if (!args.quiet)
    std::printf("run: %d frames -> %s (%.3f ms/frame, weights %s, body %s)\n", T, args.output.c_str(),
                1e3 * seconds / T, args.weights.c_str(), args.body.empty() ? "built-in" : args.body.c_str());
  if (!args.quiet && args.refine)
    std::printf("run: refined (%.2f ms/frame, IMU term %s)\n%s", 1e3 * report.seconds / std::max(1, T),
                args.refine_args.original ? "original" : "rotation distance", format_refine_report(report).c_str());
  return 0;
}

const CommandRegistration registration("run", 20, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<RunArgs>();
  app.description(
      "Run the online estimator (spec 5.4) over a recorded sensor file and write the motion.\n"
      "SENSORS.npz holds imu_ori [T,6,3,3], imu_acc [T,6,3], kp2d [T,33,3] (float32, camera frame), fps (60)\n"
      "and optionally gravity [3], first_tran [3], first_frame (docs/architecture.md). The result holds\n"
      "pose [T,24,3,3], tran [T,3], confidence [T], contact [T,2].");
  app.add_option("sensors", args->sensors, "Sensor file (.npz) to process")->required()->check(CLI::ExistingFile);
  args->weights = default_model_path();
  app.add_option("--weights", args->weights,
                 "Method weights: the authors' .pt state dict or a .safetensors (import-weights, train); default: the "
                 "bundled model, " + std::string(kDefaultModel))
      ->check(CLI::ExistingFile);
  app.add_option("--body", args->body,
                 "SMPL body model converted to .npz (body-default.md section 2); default: the built-in body")
      ->check(CLI::ExistingFile);
  app.add_option("-o,--output", args->output, "Result file (.npz) to write")->required();
  app.add_option("--bvh", args->bvh,
                 "Also write the motion as a motion file, by extension: .bvh (Y up) or .npz (AMASS layout, Z up), "
                 "in the frame --origin names");
  add_origin_option(app, args->origin);
  app.add_flag("--reproj", args->reproj, "Enable the closed-form reprojection translation step (off in the paper)");
  app.add_flag("--live", args->live,
               "Live-demo settings: confidence range (0.85, 0.9), translation filter 0.01, landmark cache");
  app.add_flag("--no-floor", args->no_floor, "Disable the flat-floor correction (e.g. for a moving camera)");
  app.add_flag("--no-vision", args->no_vision,
               "Treat every keypoint confidence as 0: the IMU-only path (for comparison)");
  CLI::Option* refine_flag = app.add_flag("--refine", args->refine,
               "Refine the online result offline (spec 8, docs/refinement.md) before writing it: -o and --bvh then "
               "hold the refined motion");
  app.add_option("--online", args->online_output, "With --refine: also write the online (unrefined) result here")
      ->needs(refine_flag);
  add_refine_options(app, args->refine_args);
  app.add_flag("-q,--quiet", args->quiet, "No progress or summary lines");
  return [args] { return run(*args); };
});

}  // namespace
}  // namespace robustcap::cli
