// `robustcap train`: trains the six networks with libtorch and exports one .safetensors file that
// `robustcap run` loads as is. Compiled only when the trainer library was built.
#ifdef ROBUSTCAP_HAVE_TRAIN

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "../command_registry.h"
#include "robustcap/base/error.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/safetensors.h"
#include "robustcap/train/recipe.h"
#include "robustcap/train/trainer.h"
#include "robustcap/train/training_clip.h"

namespace robustcap::cli {
namespace {

namespace fs = std::filesystem;

struct TrainArgs {
  std::string data;
  std::string config = "small";
  std::vector<std::string> nets;
  std::vector<std::string> widths;
  std::vector<std::string> learning_rates;
  std::vector<std::string> dropouts;
  std::vector<std::string> holdout;
  int epochs = 0;
  int threads = 2;
  std::uint64_t seed = 1;
  int batch = 256;
  bool resume = false;
  bool export_only = false;
  int stop_after = 0;
  std::string device = "cpu";
  std::string precision = "auto";
  std::string work_dir;
  std::string output;
  bool quiet = false;
};

std::vector<std::string> split_commas(const std::vector<std::string>& items) {
  std::vector<std::string> out;
  for (const auto& item : items) {
    std::stringstream ss(item);
    std::string part;
    while (std::getline(ss, part, ','))
      if (!part.empty()) out.push_back(part);
  }
  return out;
}

std::string duration_text(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return "--";
  const long s = std::lround(seconds);
  char buf[32];
  if (s >= 3600) std::snprintf(buf, sizeof buf, "%ldh%02ldm", s / 3600, (s / 60) % 60);
  else std::snprintf(buf, sizeof buf, "%ldm%02lds", s / 60, s % 60);
  return buf;
}

void print_progress(const train::EpochReport& r, const train::NetRecipe& recipe) {
  constexpr int kBar = 24;
  const int filled = r.epochs > 0 ? r.epoch * kBar / r.epochs : kBar;
  std::string bar(static_cast<std::size_t>(filled), '#');
  bar.resize(kBar, '.');
  const double eta = r.epoch > 0 ? r.elapsed_s / r.epoch * (r.epochs - r.epoch) : NAN;
  const char* metric = recipe.metric == train::Metric::kMeanJointDistance ? "val dist" : "val loss";
  std::fprintf(stderr, "\r%s [%s] epoch %d/%d  loss %.5g  %s %.5g (best %.5g)  lr %.1e  ETA %s   ",
               std::string(train::net_prefix(r.net)).c_str(), bar.c_str(), r.epoch, r.epochs, r.train_loss, metric,
               r.validation_metric, r.best_metric, r.learning_rate, duration_text(eta).c_str());
  std::fflush(stderr);
}

// Held-out default: every 10th distinct sequence (sorted), at least one, so the split is stable.
std::vector<std::string> default_holdout(const std::vector<train::TrainingClip>& clips) {
  std::set<std::string> sequences;
  for (const auto& c : clips) sequences.insert(c.sequence);
  std::vector<std::string> out;
  int i = 0;
  for (const auto& s : sequences)
    if (i++ % 10 == 9) out.push_back(s);
  if (out.empty() && sequences.size() > 1) out.push_back(*sequences.rbegin());
  return out;
}

// NET=VALUE items (--width rnn4=128, --lr rnn4=1e-3); a width must be a whole number >= 1, a learning
// rate a positive number.
std::map<train::Net, double> parse_per_net(const std::vector<std::string>& values, const char* option,
                                           const char* value_name, const char* example, double minimum_integer) {
  std::map<train::Net, double> out;
  for (const auto& item : split_commas(values)) {
    const auto eq = item.find('=');
    if (eq == std::string::npos)
      throw Error(ErrorKind::kUsage, std::string(option) + ": expected NET=" + value_name + " (e.g. " + example + "), got '" + item + "'");
    const train::Net net = train::parse_net(item.substr(0, eq));
    double value = 0;
    try {
      std::size_t used = 0;
      value = std::stod(item.substr(eq + 1), &used);
      if (used != item.size() - eq - 1) value = 0;
    } catch (const std::exception&) {
      value = 0;
    }
    const bool whole = minimum_integer > 0;
    if (!(value > 0) || !std::isfinite(value) || (whole && (value < minimum_integer || value != std::floor(value))))
      throw Error(ErrorKind::kUsage, std::string(option) + " " + item + ": expected a positive " +
                                         (whole ? "integer" : "number"));
    out[net] = value;
  }
  return out;
}

int run_train(const TrainArgs& args) {
  const train::Config config = train::parse_config(args.config);
  std::vector<train::Net> nets;
  for (const auto& name : split_commas(args.nets)) nets.push_back(train::parse_net(name));
  if (nets.empty()) nets.assign(train::kAllNets.begin(), train::kAllNets.end());
  const std::map<train::Net, double> widths = parse_per_net(args.widths, "--width", "WIDTH", "rnn4=128", 1.0);
  const std::map<train::Net, double> learning_rates = parse_per_net(args.learning_rates, "--lr", "RATE", "rnn4=1e-3", 0.0);
  const std::map<train::Net, double> dropouts = parse_per_net(args.dropouts, "--dropout", "P", "rnn4=0.1", 0.0);
  for (const auto& [net, p] : dropouts)
    if (p >= 1.0) throw Error(ErrorKind::kUsage, "--dropout " + std::string(train::net_prefix(net)) + ": expected a value in (0, 1)");
  if (args.output.empty()) throw Error(ErrorKind::kUsage, "train: expected -o MODEL.safetensors");

  train::TrainOptions options;
  options.work_dir = args.work_dir.empty() ? fs::path(args.output + ".work") : fs::path(args.work_dir);
  options.batch_size = args.batch;
  options.threads = args.threads;
  options.seed = args.seed;
  options.resume = args.resume;
  if (args.epochs != 0) options.epochs = args.epochs;
  options.stop_after_epochs = args.stop_after;
  options.device = args.device;
  options.precision = train::parse_precision(args.precision);
  options.validate();

  bool all_finished = true;
  if (!args.export_only) {
    if (args.data.empty()) throw Error(ErrorKind::kUsage, "train: expected --data SHARDS (or --export-only)");
    auto clips = train::load_shard_clips(args.data);
    auto holdout = split_commas(args.holdout);
    if (holdout.empty()) holdout = default_holdout(clips);
    const std::size_t total_clips = clips.size();
    const train::TrainingSet data = train::split_by_sequence(std::move(clips), holdout);
    if (!args.quiet) {
      std::string held;
      for (const auto& h : holdout) held += (held.empty() ? "" : ", ") + h;
      std::fprintf(stderr, "train: %zu clips from %s; %zu train, %zu validation (held out: %s); %s forward, %d threads\n",
                   total_clips, args.data.c_str(), data.train.size(), data.validation.size(), held.c_str(),
                   std::string(train::to_string(train::resolve_precision(options.precision))).c_str(), options.threads);
    }

    for (train::Net net : nets) {
      train::NetRecipe recipe = train::make_recipe(net, config);
      if (auto it = widths.find(net); it != widths.end()) recipe.hidden_size = static_cast<int>(it->second);
      if (auto it = learning_rates.find(net); it != learning_rates.end())
        recipe.learning_rate = static_cast<float>(it->second);
      if (auto it = dropouts.find(net); it != dropouts.end()) recipe.dropout = static_cast<float>(it->second);
      const auto result = train::train_network(recipe, data, options, [&](const train::EpochReport& r) {
        if (!args.quiet) print_progress(r, recipe);
      });
      all_finished = all_finished && result.finished;
      if (!args.quiet) {
        std::fprintf(stderr, "\n%s: %d epochs, best %s %.6g at epoch %d, %s (%lld train / %lld validation samples)%s\n",
                     std::string(train::net_prefix(net)).c_str(), result.epochs_done,
                     recipe.metric == train::Metric::kMeanJointDistance ? "validation distance (m)" : "validation loss",
                     result.best_metric, result.best_epoch, duration_text(result.elapsed_s).c_str(),
                     static_cast<long long>(result.train_samples), static_cast<long long>(result.validation_samples),
                     result.finished ? "" : " [stopped; continue with --resume]");
      }
    }
  }

  // Export every network trained in this work directory so far (an earlier call may have trained
  // the others), under the authors' names.
  io::TensorMap tensors;
  std::vector<std::string> missing;
  // The frame rate and velocity scale the networks were trained for, checked by the loader.
  std::map<std::string, std::string> metadata = fusion::method_metadata();
  metadata["format"] = "robustcap-weights";
  metadata["config"] = args.config;
  metadata["seed"] = std::to_string(args.seed);
  for (train::Net net : train::kAllNets) {
    train::NetRecipe recipe = train::make_recipe(net, config);
    if (auto it = widths.find(net); it != widths.end()) recipe.hidden_size = static_cast<int>(it->second);
    const fs::path best = options.work_dir / std::string(train::net_prefix(net)) / "best.pt";
    if (!fs::exists(best)) {
      missing.emplace_back(train::net_prefix(net));
      continue;
    }
    auto weights = train::best_weights(recipe, options.work_dir);
    tensors.merge(weights);
    metadata[std::string(train::net_prefix(net)) + ".width"] = std::to_string(recipe.hidden_size);
  }
  io::write_safetensors(args.output, tensors, metadata);
  if (!args.quiet) {
    std::fprintf(stderr, "train: wrote %zu tensors to %s\n", tensors.size(), args.output.c_str());
    if (!missing.empty()) {
      std::string list;
      for (const auto& m : missing) list += (list.empty() ? "" : ", ") + m;
      std::fprintf(stderr, "train: note: %s not trained yet; `robustcap run` needs all six networks\n", list.c_str());
    }
  }
  return all_finished ? 0 : 3;
}

CommandRegistration registration("train", 80, [](CLI::App& app) -> RunFunction {
  auto args = std::make_shared<TrainArgs>();
  app.description(
      "Train the method's networks (spec §7) with libtorch on training shards and export them as one\n"
      ".safetensors file under the authors' tensor names, loadable by `robustcap run`. Per network it\n"
      "writes checkpoints, log.csv and curve.svg under the work directory. Exit code 3 when stopped\n"
      "early by --stop-after (continue with --resume).");
  app.add_option("--data", args->data, "directory of training shards (shard_*.npz, docs/shards.md)");
  app.add_flag("--export-only", args->export_only,
               "train nothing: export the best weights of every network in the work directory to -o");
  app.add_option("--config", args->config,
                 "cpu: the bundled default model's recipe (256 wide joint nets, rnn4 384, rnn6 192, rnn3/rnn8 128; 12-30 "
                 "epochs, cosine lr annealing; models/README.md); small: 64 wide (rnn4/rnn6 96), short schedules, for a "
                 "laptop; paper: the authors' widths (512; rnn4 1280, rnn6 1024) and epochs (spec §7.2)")
      ->capture_default_str();
  app.add_option("--nets", args->nets, "networks to train, comma-separated (default all: rnn2,rnn3,rnn4,rnn6,rnn7,rnn8)");
  app.add_option("--width", args->widths, "override a network's width, NET=WIDTH (e.g. --width rnn4=128); repeatable");
  app.add_option("--lr", args->learning_rates,
                 "override a network's Adam learning rate, NET=RATE (e.g. --lr rnn4=1e-3; spec §7.2 gives 1e-3, rnn4 "
                 "1e-4); repeatable");
  app.add_option("--dropout", args->dropouts,
                 "override a network's dropout, NET=P (e.g. --dropout rnn4=0.1; spec §7.2: 0.4, rnn7 0.1); repeatable");
  app.add_option("--epochs", args->epochs, "epochs for every selected network (default: the configuration's)");
  app.add_option("--holdout", args->holdout,
                 "sequences held out for validation (file stems, comma-separated; default every 10th sequence)");
  app.add_option("--threads", args->threads, "CPU threads for libtorch (intra- and inter-op)")->capture_default_str();
  app.add_option("--seed", args->seed, "seed of weights, shuffling, dropout and noise")->capture_default_str();
  app.add_option("--batch", args->batch, "training chunks per batch")->capture_default_str();
  app.add_flag("--resume", args->resume, "continue every network from its last epoch checkpoint in the work directory");
  app.add_option("--stop-after", args->stop_after,
                 "stop each network after this many epochs in this call (as if interrupted; 0 = never)")
      ->capture_default_str();
  app.add_option("--device", args->device, "cpu, or cuda with a CUDA build of libtorch (docs/training.md)")
      ->capture_default_str();
  app.add_option("--precision", args->precision,
                 "forward arithmetic on the CPU: fp32, bf16 (mixed precision: bfloat16 matrix products, float32 "
                 "weights, gradients, Adam, losses and validation; about 2.5x faster with AVX-512 BF16) or auto (bf16 "
                 "where the CPU has AVX-512 BF16)")
      ->capture_default_str();
  app.add_option("--work-dir", args->work_dir, "checkpoints, logs and plots (default: MODEL.safetensors.work)");
  app.add_option("-o,--output", args->output, "the .safetensors file to write")->required();
  app.add_flag("-q,--quiet", args->quiet, "no progress bar or summary");
  return [args] { return run_train(*args); };
});

}  // namespace
}  // namespace robustcap::cli

#endif  // ROBUSTCAP_HAVE_TRAIN
