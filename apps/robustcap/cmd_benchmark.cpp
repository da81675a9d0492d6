// robustcap benchmark: the fixed held-out evaluation suite of the default model (models/README.md).
// Held-out CMU motions and the HDM05 clips through synthetic sensors under the vision presets and
// IMU only; one table per group and their mean.
#include <fnmatch.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "command_registry.h"
#include "motion_files.h"
#include "refine_options.h"
#include "default_model.h"
#include "precision_option.h"
#include "progress_bar.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/eval/benchmark_suite.h"
#include "robustcap/eval/report.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/motion/motion_file.h"
#include "robustcap/motion/resample.h"

namespace robustcap::cli {
namespace {

namespace fs = std::filesystem;

// The held-out CMU motions of the default model (models/README.md): never trained on, never used
// for early stopping.
constexpr const char* kHeldOutCmu = "02_*,13_*,131_*,61_01,61_02,61_03,61_04";

struct BenchmarkArgs {
  std::string cmu;
  std::string cmu_clips = kHeldOutCmu;
  std::string hdm05;
  std::string weights;
  std::string vision = "none,light,heavy";
  bool no_imu_only = false;
  std::uint64_t seed = 2023;
  int threads = 0;
  int max_clips = 0;
  std::string output;
  bool markdown = false;
  bool quiet = false;
  std::string refine;          // conditions to refine after the online pass
  bool refine_both = false;    // both IMU-term variants
  RefineArgs refine_args;
  std::string precision;          // of the main runs
  std::string compare_precision;  // other precisions compared with the main runs
};

std::string lower_extension(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

// Motion files under `dir` (recursively) whose stem matches one of `patterns`, sorted by stem.
std::vector<fs::path> find_motions(const std::string& dir, const std::vector<std::string>& patterns, const char* option) {
  if (!fs::is_directory(dir))
    throw Error(ErrorKind::kIo, std::string(option) + " " + dir + ": expected a folder of motion files, got " +
                                    (fs::exists(dir) ? "a file" : "nothing (it does not exist)"));
  std::vector<fs::path> files;
  for (const auto& entry : fs::recursive_directory_iterator(dir, fs::directory_options::follow_directory_symlink)) {
    const fs::path& p = entry.path();
    const std::string ext = lower_extension(p);
    if (!entry.is_regular_file() || (ext != ".bvh" && ext != ".amc" && ext != ".npz")) continue;
    const std::string stem = p.stem().string();
    const bool wanted = patterns.empty() || std::any_of(patterns.begin(), patterns.end(), [&](const std::string& pattern) {
                          return fnmatch(pattern.c_str(), stem.c_str(), 0) == 0;
                        });
    if (wanted) files.push_back(p);
  }
  std::sort(files.begin(), files.end(), [](const fs::path& a, const fs::path& b) { return a.stem() < b.stem(); });
  if (files.empty())
    throw Error(ErrorKind::kMissing, std::string(option) + " " + dir + ": expected motion files" +
                                         (patterns.empty() ? "" : " named like the clips asked for") + ", found none");
  return files;
}

int run_benchmark(const BenchmarkArgs& args) {
  if (args.cmu.empty() && args.hdm05.empty())
    throw Error(ErrorKind::kUsage, "benchmark: expected --cmu DIR and/or --hdm05 DIR (the unpacked corpora, see --help)");
  const std::string weights_path = args.weights.empty() ? default_model_path() : args.weights;
  if (!fs::is_regular_file(weights_path))
    throw Error(ErrorKind::kIo, weights_path + ": no such file (expected method weights; --weights W)");

  eval::SuiteOptions options;
  options.seed = args.seed;
  options.vision = split_commas(args.vision);
  options.imu_only = !args.no_imu_only;
  options.threads = args.threads;
  options.refine = split_commas(args.refine);
  options.refine_original_too = args.refine_both;
  std::optional<refine::PosePrior> prior;
  if (!options.refine.empty()) {
    options.refine_options = refine_options(args.refine_args);
    if (args.refine_args.original && !args.refine_both) {
      throw Error(ErrorKind::kUsage, "benchmark: --refine-original applies to `refine`; here use --refine-both to add the "
                                     "original objective's runs");
    }
    prior.emplace(refine::load_pose_prior(args.refine_args.prior));
    options.prior = &*prior;
  }
  options.validate();

  const body::BodyModel body = body::BodyModel::default_body();
  // Every precision is made from the weights as loaded (converting a quantised net again would
  // lose accuracy twice).
  const fusion::MethodWeights loaded = fusion::MethodWeights::load(weights_path);
  const fusion::MethodWeights weights =
      loaded.with_precision(nn::parse_precision(args.precision).value_or(loaded.stored_precision()));
  for (const std::string& name : split_commas(args.compare_precision)) {
    const std::optional<nn::Precision> p = nn::parse_precision(name);
    if (!p) throw Error(ErrorKind::kUsage, "benchmark --compare-precision: expected fp32, bf16 or int8, got '" + name + "'");
    options.compare.push_back({name + " vs " + precision_name(weights), loaded.with_precision(*p)});
  }

  // The clips: every readable file, resampled to 60 fps; unreadable ones are listed and skipped.
  struct Source {
    std::string group;
    std::vector<fs::path> files;
  };
  std::vector<Source> sources;
  if (!args.cmu.empty()) sources.push_back({"held-out CMU", find_motions(args.cmu, split_commas(args.cmu_clips), "--cmu")});
  if (!args.hdm05.empty()) sources.push_back({"HDM05", find_motions(args.hdm05, {}, "--hdm05")});
  std::vector<eval::SuiteClip> clips;
  std::vector<std::string> skipped;
  for (const Source& source : sources) {
    int taken = 0;
    for (const fs::path& file : source.files) {
      if (args.max_clips > 0 && taken >= args.max_clips) break;
      try {
        motion::Motion m = motion::load_motion(file, body);
        if (std::abs(m.fps - fusion::kNetworkFps) > 1e-6) m = motion::resample(m, fusion::kNetworkFps);
        if (m.frames() < eval::kMinSuiteFrames)
          throw Error(ErrorKind::kValue, file.string() + ": expected at least " + std::to_string(eval::kMinSuiteFrames) +
                                             " frames at 60 fps, got " + std::to_string(m.frames()));
        clips.push_back({file.stem().string(), source.group, std::move(m)});
        ++taken;
      } catch (const Error& e) {
        skipped.push_back(e.what());
      }
    }
  }
  if (!args.quiet) {
    for (const std::string& s : skipped) std::fprintf(stderr, "benchmark: skipped %s\n", s.c_str());
    std::fprintf(stderr, "benchmark: %zu clips (%zu skipped), conditions: %s%s; weights %s\n", clips.size(),
                 skipped.size(), options.imu_only ? "imu_only," : "", args.vision.c_str(), weights_path.c_str());
  }
  if (clips.empty()) throw Error(ErrorKind::kMissing, "benchmark: no readable clip");

  ProgressBar bar("clips", !args.quiet);
  const eval::SuiteResults results =
      eval::run_suite(weights, body, clips, options, [&](int done, int total) { bar.update(done, total); });
  const auto summary = eval::summarize_suite(results);
  std::printf("%s", eval::format_suite_tables(summary, args.markdown).c_str());
  const auto differences = eval::summarize_differences(results);
  if (!differences.empty()) std::printf("\n%s", eval::format_difference_tables(differences, args.markdown).c_str());
  if (!args.output.empty()) {
    std::error_code ec;
    fs::create_directories(args.output, ec);
    if (ec) throw Error(ErrorKind::kIo, args.output + ": cannot create directory (" + ec.message() + ")");
    nlohmann::json json = eval::suite_to_json(results, summary);
    json["weights"] = fs::path(weights_path).filename().string();
    json["seed"] = args.seed;
    json["skipped"] = skipped;
    eval::write_text_file(fs::path(args.output) / "benchmark.json", json.dump(1) + "\n");
    std::string markdown = eval::format_suite_tables(summary, true);
    if (!differences.empty()) markdown += "\n" + eval::format_difference_tables(differences, true);
    eval::write_text_file(fs::path(args.output) / "benchmark.md", markdown);
    if (!args.quiet) std::fprintf(stderr, "benchmark: wrote benchmark.json and benchmark.md to %s\n", args.output.c_str());
  }
  return 0;
}

const CommandRegistration registration("benchmark", 62, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<BenchmarkArgs>();
  app.description(
      "The held-out evaluation suite (models/README.md): every clip through six synthetic IMUs and the 2D\n"
      "keypoints of a level camera in front of the subject, under each vision preset (none, light, heavy:\n"
      "occlusions, dark, out-of-view and lost stretches) and with vision off (IMU only), with the root known\n"
      "at frame 0. Prints one table per group and their mean: MPJPE and PA-MPJPE on the 24 joints (root\n"
      "aligned), global angular error, root position error (no alignment), jitter, and the joint error of\n"
      "the frames in each confidence regime (high: vision joints; lerp; low: inertial joints). Fixed seeds:\n"
      "the same files and weights give the same numbers.\n\n"
      "The corpora are not part of the repository; unpack them first, e.g.\n"
      "  tar xJf ../shared/data/cmu-corpus/cmu-corpus.tar.xz -C build/\n"
      "  tar xJf ../shared/data/hdm05/hdm05-clips.tar.xz -C build/\n"
      "  build/robustcap benchmark --cmu build/cmu-corpus/bvh --hdm05 build/hdm05");
  app.add_option("--cmu", args->cmu, "folder searched recursively for the held-out CMU motions (.bvh, .amc, .npz)");
  app.add_option("--cmu-clips", args->cmu_clips,
                 "which CMU motions, comma-separated file-stem patterns (default: the default model's held-out set)")
      ->capture_default_str();
  app.add_option("--hdm05", args->hdm05, "folder of HDM05 ASF/AMC clips (amc/ and asf/); every .amc is a clip");
  app.add_option("--weights", args->weights, "method weights (default: " + std::string(kDefaultModel) + ")");
  app.add_option("--vision", args->vision, "vision presets to run fusion under, comma-separated")->capture_default_str();
  app.add_flag("--no-imu-only", args->no_imu_only, "skip the IMU-only run");
  app.add_option("--seed", args->seed, "suite seed (cameras are fixed; confidences, noise and episodes follow the seed)")
      ->capture_default_str();
  app.add_option("--threads", args->threads, "clips run in parallel (0 = all cores)")->capture_default_str();
  app.add_option("--max-clips", args->max_clips, "at most this many clips per group (0 = all), for a quick look")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("-o,--output", args->output, "folder to write benchmark.json (every run) and benchmark.md into");
  app.add_flag("--markdown", args->markdown, "print the tables as Markdown (as in the model card)");
  app.add_flag("-q,--quiet", args->quiet, "no progress or skip lines (the tables are still printed)");
  app.add_option("--refine", args->refine,
                 "conditions to refine offline after the online pass (spec 8, docs/refinement.md), comma-separated, "
                 "e.g. imu_only,none,light: each adds a row '<condition>+refine'");
  app.add_flag("--refine-both", args->refine_both,
               "also refine with the original objective (IMU term without gradient): rows '<condition>+refine-original'");
  add_refine_options(app, args->refine_args, /*with_K=*/false);
  add_precision_option(app, args->precision);
  app.add_option("--compare-precision", args->compare_precision,
                 "precisions whose output is compared with the main runs' on the same sensors, comma-separated "
                 "(e.g. bf16,int8): adds a table of the mean joint-angle and root-position differences per group");
  return [args] { return run_benchmark(*args); };
});

}  // namespace
}  // namespace robustcap::cli
