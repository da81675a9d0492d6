// robustcap run: the online estimator over a recorded sensor file (docs/architecture.md contracts),
// or over many (files and directories of them) with the batched runner, one result file each.
#include <chrono>
#include <cstdio>
#include <algorithm>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "command_registry.h"
#include "default_model.h"
#include "origin_option.h"
#include "precision_option.h"
#include "progress_bar.h"
#include "refine_options.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/eval/result_motion.h"
#include "robustcap/fusion/batch_runner.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/motion/motion_file.h"

namespace robustcap::cli {
namespace {

namespace fs = std::filesystem;

constexpr int kProgressEvery = 600;  // frames between progress lines (10 s of data)

struct RunArgs {
  std::vector<std::string> inputs;  // one sensor file (-o is the result file), or several / directories
  std::string sensors;              // the one sensor file of the single form
  std::string weights;
  std::string body;
  std::string output;
  std::string bvh;
  std::string origin;
  std::string precision;
  bool reproj = false;
  bool live = false;
  bool no_floor = false;
  bool no_vision = false;
  bool quiet = false;
  bool refine = false;
  std::string online_output;
  RefineArgs refine_args;
  int threads = 0;
  int batch = nn::kMaxStepBatch;
};

// The estimator options both forms share (the single form then takes the file's gravity).
fusion::EstimatorOptions estimator_options(const RunArgs& args) {
  fusion::EstimatorOptions options = args.live ? fusion::EstimatorOptions::live_values() : fusion::EstimatorOptions{};
  options.use_reprojection = args.reproj;
  options.use_flat_floor = !args.no_floor;
  return options;
}

// The method weights of both forms, loaded once.
fusion::MethodWeights load_weights(const RunArgs& args) { return cli::load_weights(args.weights, args.precision); }

body::BodyModel load_body(const RunArgs& args) {
  return args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
}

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

  fusion::EstimatorOptions options = estimator_options(args);
  if (recording.gravity) options.camera_gravity = *recording.gravity;
  const fusion::MethodWeights weights = load_weights(args);
  const body::BodyModel body = load_body(args);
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
    std::printf("run: %d frames -> %s (%.3f ms/frame, weights %s %s, body %s)\n", T, args.output.c_str(),
                1e3 * seconds / T, args.weights.c_str(), precision_name(weights).c_str(),
                args.body.empty() ? "built-in" : args.body.c_str());
  if (!args.quiet && args.refine)
    std::printf("run: refined (%.2f ms/frame, IMU term %s)\n%s", 1e3 * report.seconds / std::max(1, T),
                args.refine_args.original ? "original" : "rotation distance", format_refine_report(report).c_str());
  return 0;
}

// One input of the batch form and where its result goes.
struct BatchFile {
  fs::path input;
  fs::path output;
};

bool is_under(const fs::path& path, const fs::path& dir) {
  const fs::path p = fs::weakly_canonical(path), d = fs::weakly_canonical(dir);
  auto pi = p.begin();
  for (auto di = d.begin(); di != d.end(); ++di, ++pi)
    if (pi == p.end() || *pi != *di) return false;
  return true;
}

// The inputs as files with their outputs: a file goes to OUT_DIR/<its name>, a directory's .npz files
// (searched recursively, OUT_DIR left out) to OUT_DIR/<their path below the directory>. Throws
// robustcap::Error(kUsage) naming the inputs when two would write the same output, an output would
// overwrite an input, or a directory holds no .npz file.
std::vector<BatchFile> batch_files(const std::vector<std::string>& inputs, const fs::path& out_dir) {
  std::vector<BatchFile> files;
  for (const std::string& input : inputs) {
    const fs::path in(input);
    if (!fs::is_directory(in)) {
      files.push_back({in, out_dir / in.filename()});
      continue;
    }
    std::vector<BatchFile> found;
    for (const auto& entry : fs::recursive_directory_iterator(in)) {
      if (!entry.is_regular_file() || entry.path().extension() != ".npz" || is_under(entry.path(), out_dir)) continue;
      found.push_back({entry.path(), out_dir / fs::relative(entry.path(), in)});
    }
    if (found.empty())
      throw Error(ErrorKind::kUsage, input + ": expected sensor files (.npz) in the directory, found none");
    std::sort(found.begin(), found.end(), [](const BatchFile& a, const BatchFile& b) { return a.input < b.input; });
    files.insert(files.end(), found.begin(), found.end());
  }
  std::map<fs::path, fs::path> writer;  // output -> input
  for (const BatchFile& f : files) {
    const fs::path key = fs::weakly_canonical(f.output);
    if (const auto it = writer.find(key); it != writer.end())
      throw Error(ErrorKind::kUsage, it->second.string() + " and " + f.input.string() + ": both would write " +
                                         f.output.string() + " (expected inputs of distinct names)");
    writer.emplace(key, f.input);
    if (fs::exists(f.input) && key == fs::weakly_canonical(f.input))
      throw Error(ErrorKind::kUsage, f.input.string() + ": its result would overwrite it (expected -o a directory "
                                                         "other than the input's)");
  }
  return files;
}

// The batch form: every input through the batched runner, one result file each. A file that cannot
// be read or run is skipped with one line naming it; the exit code is then 2.
int run_batch(const RunArgs& args) {
  if (args.refine || !args.online_output.empty() || !args.bvh.empty())
    throw Error(ErrorKind::kUsage, "run: --refine, --online and --bvh take one input file, got " +
                                       std::to_string(args.inputs.size()) + " inputs (or a directory)");
  const fs::path out_dir(args.output);
  if (fs::exists(out_dir) && !fs::is_directory(out_dir))
    throw Error(ErrorKind::kUsage, args.output + ": expected a directory for the results of several inputs, got a file");
  const std::vector<BatchFile> files = batch_files(args.inputs, out_dir);
  const fusion::MethodWeights weights = load_weights(args);
  const body::BodyModel body = load_body(args);
  const fusion::EstimatorOptions options = estimator_options(args);

  ProgressBar bar("files", !args.quiet);
  std::vector<std::int64_t> frames(files.size(), 0);
  fusion::BatchSequences sequences;
  sequences.count = static_cast<int>(files.size());
  sequences.load = [&](int i) {
    fusion::SensorRecording recording = fusion::read_sensor_recording(files[static_cast<std::size_t>(i)].input);
    if (args.no_vision) fusion::disable_vision(recording);
    return recording;
  };
  sequences.done = [&](int i, fusion::SequenceResult& result) {
    const fs::path& out = files[static_cast<std::size_t>(i)].output;
    if (out.has_parent_path()) fs::create_directories(out.parent_path());
    fusion::write_result_file(out, result);
    frames[static_cast<std::size_t>(i)] = result.frames;
  };
  sequences.failed = [&](const fusion::SequenceFailure& f) {
    bar.interrupt();
    const std::string input = files[static_cast<std::size_t>(f.index)].input.string();
    // Messages name their file; a message that does not gets the name in front.
    const bool named = f.message.find(input) != std::string::npos;
    std::fprintf(stderr, "run: skipped %s%s%s\n", named ? "" : input.c_str(), named ? "" : ": ", f.message.c_str());
  };
  fusion::BatchRunOptions run_options;
  run_options.threads = args.threads;
  run_options.batch = args.batch;
  run_options.progress = [&](const fusion::BatchProgress& p) {
    bar.update(p.fraction, p.finished, p.sequences, std::to_string(p.frames_done) + " frames");
  };
  const int threads = args.threads > 0 ? args.threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  const auto start = std::chrono::steady_clock::now();
  const int failed = fusion::run_sequences(weights, body, options, sequences, run_options);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::int64_t total = 0;
  for (const std::int64_t n : frames) total += n;
  const int written = static_cast<int>(files.size()) - failed;
  if (!args.quiet)
    std::printf("run: %d files, %lld frames -> %s (%.0f frames/s, %d threads, batch %d, weights %s %s, body %s)\n",
                written, static_cast<long long>(total), args.output.c_str(), seconds > 0 ? total / seconds : 0.0,
                std::min(threads, static_cast<int>(files.size())), args.batch, args.weights.c_str(),
                precision_name(weights).c_str(), args.body.empty() ? "built-in" : args.body.c_str());
  if (failed > 0) {
    std::fprintf(stderr, "run: %d of %zu files skipped (named above); the other %d written to %s\n", failed,
                 files.size(), written, args.output.c_str());
    return 2;
  }
  return 0;
}

// The single form (one sensor file, -o the result file) exactly as before; anything else the batch form.
int run_command(RunArgs& args) {
  if (args.inputs.size() == 1 && !fs::is_directory(args.inputs.front())) {
    args.sensors = args.inputs.front();
    return run(args);
  }
  return run_batch(args);
}

const CommandRegistration registration("run", 20, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<RunArgs>();
  app.description(
      "Run the online estimator (spec 5.4) over a recorded sensor file and write the motion.\n"
      "With several inputs, or a directory (searched for .npz files), every file runs in lockstep batches\n"
      "(--threads, --batch) and -o names a directory that gets one result file per input, by file name (by\n"
      "path below the directory for a directory's files); a file that cannot be read is skipped with one\n"
      "line naming it, the others still run, and the exit code is 2.\n"
      "SENSORS.npz holds imu_ori [T,6,3,3], imu_acc [T,6,3], kp2d [T,33,3] (float32, camera frame), fps (60)\n"
      "and optionally gravity [3], first_tran [3], first_frame (docs/architecture.md). The result holds\n"
      "pose [T,24,3,3], tran [T,3], confidence [T], contact [T,2].");
  app.add_option("sensors", args->inputs,
                 "Sensor file (.npz) to process; or several, and directories of them (the batch form)")
      ->required()
      ->check(CLI::ExistingPath);
  args->weights = default_model_path();
  app.add_option("--weights", args->weights,
                 "Method weights: the authors' .pt state dict or a .safetensors (import-weights, train); default: the "
                 "bundled model, " + std::string(kDefaultModel))
      ->check(CLI::ExistingFile);
  add_precision_option(app, args->precision);
  app.add_option("--body", args->body,
                 "SMPL body model converted to .npz (body-default.md section 2); default: the built-in body")
      ->check(CLI::ExistingFile);
  app.add_option("-o,--output", args->output,
                 "Result file (.npz) to write; with several inputs or a directory, the directory of result files")
      ->required();
  app.add_option("--threads", args->threads,
                 "Batch form: worker threads, each stepping its own batch of sequences (default: all cores)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--batch", args->batch,
                 "Batch form: sequences stepped in lockstep per thread, one weight pass serving them all")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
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
  return [args] { return run_command(*args); };
});

}  // namespace
}  // namespace robustcap::cli
