#pragma once
// The libtorch trainer of the six networks (spec §3, §7). This header does not include libtorch:
// the CLI and the tests use it through plain types, and the runtime never links it.
//
// Training one network writes, under `work_dir/<rnnK>/`:
//   checkpoint.pt, optimizer.pt, state.json, rng.pt  last finished epoch (model, Adam state, epoch,
//                                                     scheduler, best metric, RNG states), written
//                                                     atomically at the end of every epoch
//   best.pt                                          weights of the best validation metric
//   log.csv, curve.svg                               one row per epoch and the learning curve
// With `resume`, training continues from checkpoint.pt and ends with the same weights as an
// uninterrupted run with the same seed and thread count.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/io/tensor.h"
#include "robustcap/train/recipe.h"
#include "robustcap/train/training_clip.h"

namespace robustcap::train {

// Arithmetic of the training forward pass on the CPU. kBFloat16: mixed precision, the matrix
// products in bfloat16 (oneDNN; fast only with AVX-512 BF16), parameters, gradients, Adam and the
// losses in float32, validation in float32. kAuto: bfloat16 where the CPU has AVX-512 BF16.
enum class Precision : std::uint8_t { kAuto, kFloat32, kBFloat16 };
std::string_view to_string(Precision precision) noexcept;  // "auto", "fp32", "bf16"
Precision parse_precision(std::string_view text);           // throws kUsage for anything else
bool cpu_has_bf16() noexcept;                               // AVX-512 BF16
Precision resolve_precision(Precision precision) noexcept;  // kAuto -> what this CPU gets

struct TrainOptions {
  std::filesystem::path work_dir;   // checkpoints, logs and plots (one folder per network)
  int batch_size = 256;             // training chunks per batch (spec §7.1)
  int validation_batch_size = 64;   // whole validation sequences per batch
  int clip_frames = 200;            // chunk length (spec §7.1)
  bool bucket_by_length = true;     // batches of chunks of about the same length (less padding)
  int threads = 2;                  // intra-op threads (torch::set_num_threads); also inter-op
  std::uint64_t seed = 1;           // weights, shuffling, dropout and noise all follow from it
  bool resume = false;              // continue from work_dir/<rnnK>/checkpoint.pt when present
  std::optional<int> epochs;        // overrides every recipe's epochs
  int stop_after_epochs = 0;        // > 0: stop (as if interrupted) after this many epochs in this call
  std::string device = "cpu";       // "cpu" or "cuda" (needs a CUDA build of libtorch)
  Precision precision = Precision::kAuto;  // CPU forward arithmetic (see Precision)

  // Throws robustcap::Error(kUsage/kValue) naming the option.
  void validate() const;
};

// One finished epoch, for progress bars and logs.
struct EpochReport {
  Net net = Net::kRnn2;
  int epoch = 0;              // 1-based
  int epochs = 0;
  double train_loss = 0;      // frame-weighted mean over the epoch's batches
  double validation_loss = 0; // of the epoch's last validation
  double validation_metric = 0;
  double best_metric = 0;
  double learning_rate = 0;
  double elapsed_s = 0;       // wall time of this network so far (including earlier sessions)
};
using ProgressCallback = std::function<void(const EpochReport&)>;

struct NetTrainResult {
  Net net = Net::kRnn2;
  int epochs_done = 0;        // total, including resumed ones
  bool finished = false;      // false when stopped by stop_after_epochs
  double best_metric = 0;
  int best_epoch = 0;
  double elapsed_s = 0;
  std::int64_t train_samples = 0;
  std::int64_t validation_samples = 0;
};

// Trains one network on `data` with `recipe` and `options`. Throws robustcap::Error for bad data
// (no samples for this net, wrong sizes) or an unusable checkpoint.
NetTrainResult train_network(const NetRecipe& recipe, const TrainingSet& data, const TrainOptions& options,
                             const ProgressCallback& progress = {});

// The best weights of a trained network under the authors' tensor names ("rnn2.linear1.weight", ...),
// read from work_dir/<rnnK>/best.pt. Throws robustcap::Error(kMissing) when it was never trained.
io::TensorMap best_weights(const NetRecipe& recipe, const std::filesystem::path& work_dir);
// The weights of the last finished epoch (work_dir/<rnnK>/checkpoint.pt), same names.
io::TensorMap checkpoint_weights(const NetRecipe& recipe, const std::filesystem::path& work_dir);
// Freshly initialised (PyTorch default initialisation, seeded) weights of a recipe's network.
io::TensorMap initial_weights(const NetRecipe& recipe, std::uint64_t seed);

// The trainer's own forward pass (libtorch, eval mode) over one sequence: inputs [T, input_size]
// row-major, output [T, output_size]. With `init_joints` (69 values; rnn2 only) the LSTM state
// starts from init_net(init_joints), as every training chunk does; else from zeros.
std::vector<float> trainer_forward(const io::TensorMap& weights, std::string_view prefix, const std::vector<float>& inputs,
                                   int frames, const std::vector<float>* init_joints = nullptr);

// The per-frame input and label rows a recipe builds from one clip (and view for camera nets):
// inputs [T, input_size], labels [T, output_size], before augmentation.
struct Sample {
  std::vector<float> inputs;
  std::vector<float> labels;
  int frames = 0;
};
std::vector<Sample> make_samples(const NetRecipe& recipe, const std::vector<TrainingClip>& clips);

// Training steps on random data, for measuring the trainer's throughput (bench/bench_train.cpp):
// the same model, loss, noise, clipping and Adam step as train_network, on `batch_size` chunks of
// `chunk_frames` frames. The values are random (speed does not depend on them).
class TrainingStepper {
 public:
  TrainingStepper(const NetRecipe& recipe, int batch_size, int chunk_frames, int threads,
                  Precision precision = Precision::kAuto, std::uint64_t seed = 1);
  ~TrainingStepper();
  TrainingStepper(const TrainingStepper&) = delete;
  TrainingStepper& operator=(const TrainingStepper&) = delete;
  // One forward, backward and optimiser step; returns the loss.
  double step();
  std::int64_t frames_per_step() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace robustcap::train
