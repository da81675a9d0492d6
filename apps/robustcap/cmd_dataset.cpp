// robustcap dataset build: training shards (docs/shards.md) from a folder of motion files.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <optional>
#include <string>
#include <vector>

#include "command_registry.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"
#include "robustcap/synth/shards.h"

namespace robustcap::cli {
namespace {

struct DatasetArgs {
  std::string input;
  std::string output;
  int clip = 200;
  int clips_per_shard = 256;
  std::uint64_t seed = 0;
  bool mirror = false;
  std::string confidence_bank;
  std::string body;
  bool quiet = false;
};

bool is_motion_file(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".bvh" || ext == ".amc" || ext == ".npz";
}

void print_progress(const synth::DatasetProgress& p, std::chrono::steady_clock::time_point start, bool done) {
  const double fraction = p.files_total > 0 ? static_cast<double>(p.files_done) / p.files_total : 1.0;
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double eta = fraction > 0 ? elapsed * (1.0 - fraction) / fraction : 0.0;
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(fraction * kWidth + 0.5);
  std::fprintf(stderr, "\r[%s%s] %3.0f%%  %d/%d files  %d clips  ETA %.0fs ", std::string(filled, '#').c_str(),
               std::string(kWidth - filled, '.').c_str(), 100.0 * fraction, p.files_done, p.files_total, p.clips,
               eta);
  if (done) std::fprintf(stderr, "\n");
}

int run_build(const DatasetArgs& args) {
  const std::filesystem::path input(args.input);
  if (!std::filesystem::is_directory(input)) {
    throw Error(ErrorKind::kIo, args.input + ": expected a folder of motion files, got " +
                                    (std::filesystem::exists(input) ? "a file" : "nothing (it does not exist)"));
  }
  std::vector<std::filesystem::path> files;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(input)) {
    if (entry.is_regular_file() && is_motion_file(entry.path())) files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());  // the seed's clips must not depend on directory order
  if (files.empty()) throw Error(ErrorKind::kMissing, args.input + ": expected .bvh, .amc or .npz motion files, got none");

  synth::ShardOptions options;
  options.clip_frames = args.clip;
  options.clips_per_shard = args.clips_per_shard;
  options.seed = args.seed;
  options.mirror = args.mirror;
  options.validate();
  const body::BodyModel model =
      args.body.empty() ? body::BodyModel::default_body() : body::BodyModel::load_smpl_npz(args.body);
  std::optional<synth::ConfidenceBank> bank;
  if (!args.confidence_bank.empty()) bank = synth::ConfidenceBank::load_npy(args.confidence_bank);

  const auto load = [&](const std::filesystem::path& path) {
    motion::Motion m = motion::load_motion(path, model);
    if (std::abs(m.fps - options.expected_fps) > 1e-6) m = motion::resample(m, options.expected_fps);
    return m;
  };
  const auto start = std::chrono::steady_clock::now();
  const auto progress = synth::build_dataset(
      files, load, model, bank ? &*bank : nullptr, args.output, options,
      [&](const synth::DatasetProgress& p) {
        if (!args.quiet) print_progress(p, start, false);
      },
      [&](const std::filesystem::path&, const std::string& why) {
        if (!args.quiet) std::fprintf(stderr, "\rdataset: skipped %s\n", why.c_str());
      });
  if (!args.quiet) {
    print_progress(progress, start, true);
    std::fprintf(stderr, "dataset: %d clips of up to %d frames from %d of %d files -> %s\n", progress.clips, args.clip,
                 progress.files_total - progress.skipped, progress.files_total, args.output.c_str());
  }
  if (progress.clips == 0) {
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
      "Build training shards (docs/shards.md): each motion (resampled to 60 fps, first and last frame dropped) is "
      "cut into clips with a fresh random camera each (spec §6.7), root- and camera-frame IMU inputs, raw and "
      "normalised 2D keypoints and every network's labels (spec §7.2). Progress on stderr.");
  auto args = std::make_shared<DatasetArgs>();
  build->add_option("DIR", args->input, "folder searched recursively for .bvh, .amc (+ .asf) and AMASS .npz files")
      ->required();
  build->add_option("-o,--output", args->output, "folder to write shard_00000.npz, shard_00001.npz, ... into")
      ->required();
  build->add_option("--clip", args->clip, "frames per clip")->check(CLI::PositiveNumber)->capture_default_str();
  build->add_option("--clips-per-shard", args->clips_per_shard, "clips per shard file")
      ->check(CLI::PositiveNumber)->capture_default_str();
  build->add_option("--seed", args->seed, "seed of the cameras, confidences and keypoint noise")->capture_default_str();
  build->add_flag("--mirror", args->mirror, "also add every motion mirrored left-right");
  build->add_option("--confidence-bank", args->confidence_bank,
                    "recorded confidences [N,33] .npy (spec §6.7 step 6) instead of the parametric model");
  build->add_option("--body", args->body, "SMPL model .npz; default: the built-in body");
  build->add_flag("-q,--quiet", args->quiet, "no progress bar");
  return [args] { return run_build(*args); };
});

}  // namespace
}  // namespace robustcap::cli
