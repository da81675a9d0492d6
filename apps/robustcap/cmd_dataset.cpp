// robustcap dataset build: training shards (docs/shards.md) from a folder tree of motion files.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "command_registry.h"
#include "motion_files.h"
#include "progress_bar.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/synth/shards.h"

namespace robustcap::cli {
namespace {

namespace fs = std::filesystem;

struct DatasetArgs {
  std::string input;
  std::string output;
  int clip = 200;
  int clips_per_shard = 256;
  std::uint64_t seed = 0;
  bool mirror = false;
  int copies = 1;
  std::vector<double> speed = {1.0, 1.0};
  bool imu_noise = false;
  double vision_failures = 0.0;
  double camera_yaw_deg = 180.0;
  std::string exclude;
  int threads = 0;
  std::string confidence_bank;
  std::string body;
  bool quiet = false;
};

double peak_memory_mb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // Linux reports KiB
}

int run_build(const DatasetArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  int excluded_count = 0;
  const std::vector<fs::path> files = list_motion_files(args.input, args.exclude, &excluded_count);

  synth::ShardOptions options;
  options.clip_frames = args.clip;
  options.clips_per_shard = args.clips_per_shard;
  options.seed = args.seed;
  options.mirror = args.mirror;
  options.augment.copies = args.copies;
  if (args.speed.size() != 2) throw Error(ErrorKind::kUsage, "--speed: expected MIN,MAX (e.g. 0.8,1.25)");
  options.augment.speed_min = args.speed[0];
  options.augment.speed_max = args.speed[1];
  options.augment.imu_noise = args.imu_noise;
  options.augment.vision_failure_share = args.vision_failures;
  options.camera.yaw = {-args.camera_yaw_deg, args.camera_yaw_deg};
  options.validate();
  const body::BodyModel model =
      args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
  std::optional<synth::ConfidenceBank> bank;
  if (!args.confidence_bank.empty()) bank = synth::ConfidenceBank::load_npy(args.confidence_bank);

  const auto load = [&](const fs::path& path) {
    motion::LoadReport report;
    synth::LoadedMotion loaded;
    loaded.motion = motion::load_motion(path, model, {}, &report);
    loaded.flavour = report.flavour;
    loaded.warnings = report.warnings;
    return loaded;
  };
  if (!args.quiet) {
    std::fprintf(stderr, "dataset: %zu motion files under %s%s; %d pass%s%s%s%s%s\n", files.size(), args.input.c_str(),
                 excluded_count ? (" (" + std::to_string(excluded_count) + " excluded)").c_str() : "", args.copies,
                 args.copies == 1 ? "" : "es", args.mirror ? ", mirrored" : "",
                 args.copies > 1 && args.speed[1] > args.speed[0]
                     ? (", speed " + std::to_string(args.speed[0]).substr(0, 4) + "-" + std::to_string(args.speed[1]).substr(0, 4)).c_str()
                     : "",
                 args.copies > 1 && args.imu_noise ? ", IMU errors" : "",
                 args.copies > 1 && args.vision_failures > 0
                     ? (", detector failures on " + std::to_string(static_cast<int>(100 * args.vision_failures)) + "% of clips").c_str()
                     : "");
  }
  ProgressBar bar("files", !args.quiet);
  std::vector<std::string> skipped;
  synth::DatasetCallbacks callbacks;
  callbacks.on_progress = [&](const synth::DatasetProgress& p) {
    bar.update(p.files_done, p.files_total, std::to_string(p.clips) + " clips");
  };
  callbacks.on_skip = [&](const fs::path&, const std::string& why) {
    skipped.push_back(why);
    if (!args.quiet) {
      bar.interrupt();
      std::fprintf(stderr, "dataset: skipped %s\n", why.c_str());
    }
  };
  callbacks.on_warning = [&](const fs::path&, const std::string& warning) {
    if (!args.quiet) {
      bar.interrupt();
      std::fprintf(stderr, "dataset: warning: %s\n", warning.c_str());
    }
  };
  const synth::DatasetProgress p =
      synth::build_dataset(files, load, model, bank ? &*bank : nullptr, args.output, options, callbacks, args.threads);
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!args.quiet) {
    std::string flavours;
    for (const auto& [name, count] : p.flavours) flavours += (flavours.empty() ? "" : ", ") + name + " " + std::to_string(count);
    std::fprintf(stderr,
                 "dataset: read %d of %d motion files (%.1f min of motion at 60 fps; %s), skipped %d, %d warnings\n"
                 "dataset: wrote %d clips of up to %d frames (%.1f min with every pass and mirror) in %d shards to %s\n"
                 "dataset: %.1f s, peak memory %.0f MB\n",
                 p.files_total - p.skipped, p.files_total, p.source_frames / 3600.0, flavours.c_str(), p.skipped,
                 p.warnings, p.clips, args.clip, p.frames / 3600.0, p.shards, args.output.c_str(), seconds,
                 peak_memory_mb());
    for (const std::string& s : skipped) std::fprintf(stderr, "  skipped: %s\n", s.c_str());
  }
  if (p.clips == 0) {
    throw Error(ErrorKind::kValue, args.input + ": expected at least one clip, got none (every file was skipped or "
                                                "shorter than 14 frames)");
  }
  return 0;
}

const CommandRegistration registration("dataset", 70, [](CLI::App& app) -> RunFunction {
  app.description("Training data tools.");
  app.require_subcommand(1);
  CLI::App* build = app.add_subcommand(
      "build",
      "Build training shards (docs/shards.md) from a folder tree of motion files (BVH of every common flavour,\n"
      "ASF/AMC, AMASS .npz), on all cores, writing shards as they fill so memory stays bounded. Each motion\n"
      "(resampled to 60 fps, first and last frame dropped) is cut into clips, each with a fresh random camera\n"
      "(spec §6.7), root- and camera-frame IMU inputs, raw and normalised 2D keypoints and every network's\n"
      "labels (spec §7.2). A file that cannot be read is skipped with a one-line reason; the summary lists\n"
      "them. Augmentation: --mirror, and --copies N extra passes with --speed (time warp), --imu-noise\n"
      "(real-IMU errors) and --vision-failures (detector failures); pass 0 always stays clean.");
  auto args = std::make_shared<DatasetArgs>();
  build->add_option("DIR", args->input, "folder searched recursively for .bvh, .amc (+ .asf) and AMASS .npz files")
      ->required();
  build->add_option("-o,--output", args->output, "folder to write shard_00000.npz, shard_00001.npz, ... into")
      ->required();
  build->add_option("--clip", args->clip, "frames per clip")->check(CLI::PositiveNumber)->capture_default_str();
  build->add_option("--clips-per-shard", args->clips_per_shard, "clips per shard file")
      ->check(CLI::PositiveNumber)->capture_default_str();
  build->add_option("--seed", args->seed, "seed of every draw (with each file's name)")->capture_default_str();
  build->add_flag("--mirror", args->mirror, "also add every pass mirrored left-right");
  build->add_option("--copies", args->copies, "passes over every motion; passes after the first are augmented")
      ->check(CLI::PositiveNumber)->capture_default_str();
  build->add_option("--speed", args->speed, "time warp of the augmented passes: speed drawn log-uniformly in MIN,MAX")
      ->delimiter(',')->expected(2)->capture_default_str();
  build->add_flag("--imu-noise", args->imu_noise,
                  "augmented passes: orientation offset, drift and jitter, accelerometer bias and noise, gravity "
                  "leaking through the orientation error (synth/imu_noise.h)");
  build->add_option("--vision-failures", args->vision_failures,
                    "augmented passes: share of clips with detector failures, half `light`, half `heavy` (occlusions, "
                    "dark, out of view, lost)")
      ->check(CLI::Range(0.0, 1.0))->capture_default_str();
  build->add_option("--camera-yaw", args->camera_yaw_deg,
                    "random heading of each clip's camera about the subject: yaw drawn in +-DEG (spec §6.7 uses 180 "
                    "for rnn4; 0 = always from the same side)")
      ->check(CLI::Range(0.0, 180.0))->capture_default_str();
  build->add_option("--exclude", args->exclude,
                    "motions to leave out, comma-separated file-stem patterns (e.g. '02_*,13_*' for a test set)");
  build->add_option("--threads", args->threads, "worker threads (0 = all cores)")->capture_default_str();
  build->add_option("--confidence-bank", args->confidence_bank,
                    "recorded confidences [N,33] .npy (spec §6.7 step 6) instead of the parametric model");
  build->add_option("--body", args->body, "SMPL model .npz; default: the built-in body");
  build->add_flag("-q,--quiet", args->quiet, "no progress bar or summary");
  return [args] { return run_build(*args); };
});

}  // namespace
}  // namespace robustcap::cli
