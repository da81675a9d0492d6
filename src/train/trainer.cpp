// The libtorch side of the trainer: the method's recurrent block as a torch module with the authors'
// parameter names, the losses of spec §7.3-7.4, the training loop of spec §7.1 with validation,
// best-weight keeping, ReduceLROnPlateau and an atomic per-epoch checkpoint for exact resume.
//
// This is the only file that includes <torch/torch.h> (it takes ~15 s to compile).
#include <ATen/autocast_mode.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <cstring>
#include <mutex>
#include <numeric>
#include <nlohmann/json.hpp>
#include <random>
#include <sstream>

#include "learning_curve.h"
#include "robustcap/base/error.h"
#include "robustcap/body/body_model.h"
#include "robustcap/nn/method_constants.h"
#include "robustcap/train/trainer.h"

namespace robustcap::train {
namespace {

namespace fs = std::filesystem;
constexpr int kInitJoints = nn::method::kInitNetInput;  // 69

// Spec §3.1 block: linear1 -> ReLU -> Dropout -> 2-layer LSTM (inter-layer dropout) -> linear2,
// plus rnn2's init_net (spec §3.2) as Sequential indices 0/2/4. Names are the authors'.
struct RecurrentBlockImpl : torch::nn::Module {
  RecurrentBlockImpl(int input_size, int hidden_size, int output_size, int num_layers, double dropout_p,
                     bool with_init_net)
      : hidden(hidden_size), layers(num_layers) {
    rnn = register_module(
        "rnn", torch::nn::LSTM(torch::nn::LSTMOptions(hidden_size, hidden_size).num_layers(num_layers).dropout(dropout_p).batch_first(true)));
    linear1 = register_module("linear1", torch::nn::Linear(input_size, hidden_size));
    linear2 = register_module("linear2", torch::nn::Linear(hidden_size, output_size));
    dropout = register_module("dropout", torch::nn::Dropout(dropout_p));
    if (with_init_net) {
      init_net = register_module(
          "init_net", torch::nn::Sequential(torch::nn::Linear(kInitJoints, hidden_size), torch::nn::ReLU(),
                                            torch::nn::Linear(hidden_size, hidden_size * num_layers), torch::nn::ReLU(),
                                            torch::nn::Linear(hidden_size * num_layers, 2 * num_layers * hidden_size)));
    }
  }

  // x [B, T, input]; init [B, 69] or undefined. Returns [B, T, output].
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& init = {}) {
    auto y = dropout(torch::relu(linear1(x)));
    torch::Tensor out;
    if (init.defined() && !init_net.is_empty()) {
      // z viewed as [B, 2, layers, H]: h of every layer first, then c (spec §3.2).
      auto z = init_net->forward(init).view({init.size(0), 2, layers, hidden}).permute({1, 2, 0, 3});
      auto h0 = z[0].contiguous();
      auto c0 = z[1].contiguous();
      out = std::get<0>(rnn->forward(y, std::make_tuple(h0, c0)));
    } else {
      out = std::get<0>(rnn->forward(y));
    }
    return linear2(out);
  }

  int hidden;
  int layers;
  torch::nn::LSTM rnn{nullptr};
  torch::nn::Linear linear1{nullptr};
  torch::nn::Linear linear2{nullptr};
  torch::nn::Dropout dropout{nullptr};
  torch::nn::Sequential init_net{nullptr};
};
TORCH_MODULE(RecurrentBlock);

RecurrentBlock make_block(const NetRecipe& r) {
  return RecurrentBlock(r.input_size, r.hidden_size, r.output_size, r.num_layers, r.dropout, r.has_init_net);
}

io::TensorMap export_tensors(RecurrentBlock& block, std::string_view prefix) {
  io::TensorMap map;
  for (const auto& item : block->named_parameters(/*recurse=*/true)) {
    const auto t = item.value().detach().to(torch::kCPU, torch::kFloat32).contiguous();
    io::Tensor tensor;
    tensor.shape.assign(t.sizes().begin(), t.sizes().end());
    tensor.values.assign(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
    map[std::string(prefix) + "." + item.key()] = std::move(tensor);
  }
  return map;
}

void import_tensors(RecurrentBlock& block, const io::TensorMap& map, std::string_view prefix) {
  torch::NoGradGuard no_grad;
  std::string problems;
  for (auto& item : block->named_parameters(true)) {
    const std::string name = std::string(prefix) + "." + item.key();
    auto it = map.find(name);
    auto& param = item.value();
    if (it == map.end()) {
      problems += " missing " + name + ";";
      continue;
    }
    std::vector<std::int64_t> expected(param.sizes().begin(), param.sizes().end());
    if (it->second.shape != expected) {
      problems += " " + name + " is " + shape_string(it->second.shape) + ", expected " + shape_string(expected) + ";";
      continue;
    }
    param.copy_(torch::from_blob(const_cast<float*>(it->second.values.data()), param.sizes(), torch::kFloat32));
  }
  if (!problems.empty()) throw Error(ErrorKind::kShape, std::string(prefix) + " weights:" + problems);
}

// ---- data -------------------------------------------------------------------------------------

struct Sequence {
  torch::Tensor inputs;   // [T, in]
  torch::Tensor labels;   // [T, out]
  torch::Tensor counted;  // [K] int64: the frames that count in the loss; undefined = all T
};

// The frames of a camera-net sample whose mean landmark confidence is above the recipe's
// loss_min_confidence (the landmarks' confidence is every third value after the 72 IMU inputs).
torch::Tensor confident_frames(const torch::Tensor& inputs, float min_confidence) {
  constexpr int kImuInputs = body::kNumImus * (3 + 9);  // accelerations, then orientations
  constexpr int kLandmarks = body::kNumLandmarks;        // then (x, y, confidence) per landmark
  const auto confidence =
      inputs.narrow(1, kImuInputs, kLandmarks * 3).view({inputs.size(0), kLandmarks, 3}).select(2, 2).mean(1);
  return torch::nonzero(confidence > min_confidence).view({-1});
}

std::vector<Sequence> to_sequences(const std::vector<Sample>& samples, const NetRecipe& r, int chunk_frames) {
  std::vector<Sequence> out;
  const auto add = [&](torch::Tensor in, torch::Tensor lab) {
    Sequence seq{std::move(in), std::move(lab), {}};
    if (r.loss_min_confidence > 0.0f) {
      seq.counted = confident_frames(seq.inputs, r.loss_min_confidence);
      if (seq.counted.numel() == 0) return;  // nothing this net is used for
    }
    out.push_back(std::move(seq));
  };
  for (const auto& s : samples) {
    auto in = torch::from_blob(const_cast<float*>(s.inputs.data()), {s.frames, r.input_size}, torch::kFloat32).clone();
    auto lab = torch::from_blob(const_cast<float*>(s.labels.data()), {s.frames, r.output_size}, torch::kFloat32).clone();
    if (chunk_frames <= 0) {
      add(in, lab);
      continue;
    }
    for (int begin = 0; begin < s.frames; begin += chunk_frames) {
      const int len = std::min(chunk_frames, s.frames - begin);
      add(in.narrow(0, begin, len).clone(), lab.narrow(0, begin, len).clone());
    }
  }
  return out;
}

struct Batch {
  torch::Tensor inputs;  // [B, Tmax, in] zero-padded
  torch::Tensor labels;  // [N, out]: the counted frames concatenated sequence after sequence
  torch::Tensor valid;   // [N] int64 indices of the counted rows of the [B*Tmax] output
  torch::Tensor init;    // [B, 69] first-frame labels (rnn2) or undefined
};

Batch make_batch(const std::vector<Sequence>& seqs, const std::vector<std::size_t>& ids, const NetRecipe& r,
                 const torch::Device& device) {
  std::int64_t tmax = 0;
  for (auto i : ids) tmax = std::max(tmax, seqs[i].inputs.size(0));
  const auto B = static_cast<std::int64_t>(ids.size());
  auto inputs = torch::zeros({B, tmax, r.input_size});
  std::vector<torch::Tensor> labels, valid, init;
  for (std::int64_t b = 0; b < B; ++b) {
    const auto& s = seqs[ids[b]];
    const auto len = s.inputs.size(0);
    inputs[b].narrow(0, 0, len).copy_(s.inputs);
    if (s.counted.defined()) {
      labels.push_back(s.labels.index_select(0, s.counted));
      valid.push_back(s.counted + b * tmax);
    } else {
      labels.push_back(s.labels);
      valid.push_back(torch::arange(b * tmax, b * tmax + len, torch::kInt64));
    }
    if (r.has_init_net) init.push_back(s.labels[0]);
  }
  Batch batch;
  batch.inputs = inputs.to(device);
  batch.labels = torch::cat(labels).to(device);
  batch.valid = torch::cat(valid).to(device);
  if (r.has_init_net) batch.init = torch::stack(init).to(device);
  return batch;
}

// ---- losses -----------------------------------------------------------------------------------

// Spec §2 6D -> matrix, columns c0, c1, c2 = c0 x c1; [N, 24, 3, 3].
torch::Tensor r6d_to_matrix(const torch::Tensor& q) {
  auto r = q.view({q.size(0), 24, 6});
  auto a = r.narrow(2, 0, 3), b = r.narrow(2, 3, 3);
  namespace F = torch::nn::functional;
  auto c0 = F::normalize(a, F::NormalizeFuncOptions().dim(2));
  auto c1 = F::normalize(b - (c0 * b).sum(2, true) * c0, F::NormalizeFuncOptions().dim(2));
  auto c2 = torch::cross(c0, c1, 2);
  return torch::nan_to_num(torch::stack({c0, c1, c2}, 3), 0.0);
}

// Spec §1.6 bone FK from root-frame global rotations [N, 24, 3, 3] with mean-shape bones [24, 3].
torch::Tensor bone_fk(const torch::Tensor& global, const torch::Tensor& bones) {
  static constexpr int kParents[24] = {-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21};
  std::vector<torch::Tensor> p(24);
  p[0] = torch::zeros({global.size(0), 3}, global.options());
  for (int i = 1; i < 24; ++i) {
    const int parent = kParents[i];
    p[i] = p[parent] + torch::matmul(global.select(1, parent), bones[i]);
  }
  return torch::stack(p, 1);
}

torch::Tensor window_sums(const torch::Tensor& x, std::int64_t w) {
  const auto n = x.size(0);
  const auto keep = n - n % w;
  if (keep == 0) return x.narrow(0, 0, 0);
  return x.narrow(0, n - keep, keep).view({keep / w, w, x.size(1)}).sum(1);
}

struct LossContext {
  torch::Tensor bones;       // rnn7
  torch::Tensor pos_weight;  // rnn8
};

torch::Tensor compute_loss(const NetRecipe& r, const torch::Tensor& pred, const torch::Tensor& label,
                           const LossContext& ctx) {
  namespace F = torch::nn::functional;
  switch (r.loss) {
    case Loss::kMse: return F::mse_loss(pred, label);
    case Loss::kMultiWindowVelocity: {
      auto loss = F::mse_loss(pred, label);
      for (std::int64_t w : {6, 20, 60}) {
        auto sx = window_sums(pred, w), sy = window_sums(label, w);
        if (sx.size(0) > 0) loss = loss + F::mse_loss(sx, sy);
      }
      return loss;
    }
    case Loss::kRotationAndBoneFk: {
      auto fk_pred = bone_fk(r6d_to_matrix(pred), ctx.bones);
      auto fk_label = bone_fk(r6d_to_matrix(label), ctx.bones);
      return F::mse_loss(pred, label) + r.fk_weight * F::mse_loss(fk_pred, fk_label);
    }
    case Loss::kBceWithLogits:
      return F::binary_cross_entropy_with_logits(
          pred, label, F::BinaryCrossEntropyWithLogitsFuncOptions().pos_weight(ctx.pos_weight));
  }
  return F::mse_loss(pred, label);
}

double compute_metric(const NetRecipe& r, const torch::Tensor& pred, const torch::Tensor& label, double loss) {
  if (r.metric == Metric::kMeanJointDistance)
    return (pred - label).view({pred.size(0), -1, 3}).norm(2, 2).mean().item<double>();
  return loss;
}

// ---- schedule ---------------------------------------------------------------------------------

// PyTorch ReduceLROnPlateau(mode='min', factor=0.1, threshold=1e-4 rel, cooldown 0).
struct Plateau {
  double best = INFINITY;
  int bad_epochs = 0;
  // Returns true when the learning rate must drop.
  bool step(double value, int patience) {
    if (value < best * (1.0 - 1e-4)) {
      best = value;
      bad_epochs = 0;
      return false;
    }
    if (++bad_epochs > patience) {
      bad_epochs = 0;
      return true;
    }
    return false;
  }
};

struct LoopState {
  int epoch = 0;                   // epochs finished
  std::int64_t iteration = 0;      // batches finished (validation cadence)
  double learning_rate = 0;
  double best_metric = INFINITY;
  int best_epoch = 0;
  double elapsed_s = 0;
  Plateau plateau;
  std::string shuffle_rng;         // std::mt19937_64 state text
  std::vector<EpochRow> history;
};

nlohmann::json to_json(const LoopState& s) {
  nlohmann::json rows = nlohmann::json::array();
  for (const auto& h : s.history)
    rows.push_back({h.epoch, h.train_loss, h.validation_loss, h.validation_metric, h.learning_rate, h.elapsed_s});
  return {{"epoch", s.epoch},
          {"iteration", s.iteration},
          {"learning_rate", s.learning_rate},
          {"best_metric", std::isfinite(s.best_metric) ? s.best_metric : -1.0},
          {"best_epoch", s.best_epoch},
          {"elapsed_s", s.elapsed_s},
          {"plateau_best", std::isfinite(s.plateau.best) ? s.plateau.best : -1.0},
          {"plateau_bad_epochs", s.plateau.bad_epochs},
          {"shuffle_rng", s.shuffle_rng},
          {"history", rows}};
}

LoopState from_json(const nlohmann::json& j) {
  LoopState s;
  s.epoch = j.at("epoch");
  s.iteration = j.at("iteration");
  s.learning_rate = j.at("learning_rate");
  const double best = j.at("best_metric");
  s.best_metric = best < 0 ? INFINITY : best;
  s.best_epoch = j.at("best_epoch");
  s.elapsed_s = j.at("elapsed_s");
  const double pbest = j.at("plateau_best");
  s.plateau.best = pbest < 0 ? INFINITY : pbest;
  s.plateau.bad_epochs = j.at("plateau_bad_epochs");
  s.shuffle_rng = j.at("shuffle_rng");
  for (const auto& row : j.at("history"))
    s.history.push_back({row[0].get<int>(), row[1], row[2], row[3], row[4], row[5]});
  return s;
}

torch::Tensor string_tensor(const std::string& text) {
  auto t = torch::empty({static_cast<std::int64_t>(text.size())}, torch::kUInt8);
  std::memcpy(t.data_ptr<std::uint8_t>(), text.data(), text.size());
  return t;
}

std::string tensor_string(const torch::Tensor& t) {
  auto c = t.contiguous();
  return std::string(reinterpret_cast<const char*>(c.data_ptr<std::uint8_t>()), static_cast<std::size_t>(c.numel()));
}

torch::Tensor cpu_generator_state() {
  auto gen = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(gen.mutex());
  return gen.get_state();
}

void set_cpu_generator_state(const torch::Tensor& state) {
  auto gen = at::detail::getDefaultCPUGenerator();
  std::lock_guard<std::mutex> lock(gen.mutex());
  gen.set_state(state);
}

// libtorch's archive loading replaces a parameter's data whatever its shape; a checkpoint of
// another width must be refused instead of silently changing the network.
void check_loaded_shapes(RecurrentBlock& loaded, const NetRecipe& r, const fs::path& path) {
  auto reference = make_block(r);
  auto expected = reference->named_parameters(true);
  std::string problems;
  for (const auto& item : loaded->named_parameters(true)) {
    const auto* want = expected.find(item.key());
    if (want == nullptr) {
      problems += " unexpected " + item.key() + ";";
    } else if (want->sizes() != item.value().sizes()) {
      problems += " " + item.key() + " is " + shape_string(item.value().sizes()) + ", expected " +
                  shape_string(want->sizes()) + ";";
    }
  }
  if (!problems.empty())
    throw Error(ErrorKind::kShape, path.string() + ": not " + std::string(net_prefix(r.net)) + " " +
                                       std::to_string(r.hidden_size) + " wide:" + problems);
}

// One file per checkpoint, written to a temporary name and renamed: an interruption leaves either
// the previous epoch's checkpoint or this one, never a mix.
void save_checkpoint(const fs::path& path, RecurrentBlock& model, RecurrentBlock& best, torch::optim::Adam& optimizer,
                     const LoopState& state) {
  torch::serialize::OutputArchive archive, model_archive, best_archive, optimizer_archive;
  model->save(model_archive);
  best->save(best_archive);
  optimizer.save(optimizer_archive);
  archive.write("model", model_archive);
  archive.write("best", best_archive);
  archive.write("optimizer", optimizer_archive);
  archive.write("state", string_tensor(to_json(state).dump()));
  archive.write("torch_rng", cpu_generator_state());
  const fs::path tmp = path.string() + ".tmp";
  archive.save_to(tmp.string());
  fs::rename(tmp, path);
}

LoopState load_checkpoint(const fs::path& path, const NetRecipe& r, RecurrentBlock& model, RecurrentBlock& best,
                          torch::optim::Adam& optimizer) {
  try {
    torch::serialize::InputArchive archive, model_archive, best_archive, optimizer_archive;
    archive.load_from(path.string());
    archive.read("model", model_archive);
    archive.read("best", best_archive);
    archive.read("optimizer", optimizer_archive);
    model->load(model_archive);
    best->load(best_archive);
    check_loaded_shapes(model, r, path);
    check_loaded_shapes(best, r, path);
    optimizer.load(optimizer_archive);
    torch::Tensor state_text, rng;
    archive.read("state", state_text);
    archive.read("torch_rng", rng);
    set_cpu_generator_state(rng);
    return from_json(nlohmann::json::parse(tensor_string(state_text)));
  } catch (const c10::Error& e) {
    throw Error(ErrorKind::kFormat, path.string() + ": not a checkpoint of this network (" +
                                        std::string(e.what_without_backtrace()).substr(0, 200) + ")");
  } catch (const nlohmann::json::exception& e) {
    throw Error(ErrorKind::kFormat, path.string() + ": checkpoint state is corrupt: " + e.what());
  }
}

void copy_parameters(RecurrentBlock& from, RecurrentBlock& to) {
  torch::NoGradGuard no_grad;
  auto src = from->parameters();
  auto dst = to->parameters();
  for (std::size_t i = 0; i < src.size(); ++i) dst[i].copy_(src[i]);
}

void set_threads(int threads) {
  torch::set_num_threads(threads);
  // The inter-op pool can be sized only once per process, before its first use.
  static std::once_flag once;
  std::call_once(once, [&] {
    try {
      at::set_num_interop_threads(threads);
    } catch (const c10::Error&) {
    }
  });
}

torch::Device pick_device(const std::string& name) {
  if (name == "cpu") return torch::kCPU;
  if (name == "cuda") {
    if (!torch::cuda::is_available())
      throw Error(ErrorKind::kUnsupported, "--device cuda: this libtorch build has no usable CUDA device");
    return torch::kCUDA;
  }
  throw Error(ErrorKind::kUsage, "--device: expected cpu or cuda, got '" + name + "'");
}

// The epoch's batches of chunk indices. Plain: one shuffle, consecutive batches. By length: the
// shuffled chunks are stably sorted by length and cut into batches, whose order is shuffled again,
// so a batch holds chunks of about the same length and pads little (spec §7.1 packs variable
// lengths; padding only costs time).
std::vector<std::vector<std::size_t>> shuffled_batches(const std::vector<Sequence>& seqs, int batch_size,
                                                       bool by_length, std::mt19937_64& rng) {
  std::vector<std::size_t> order(seqs.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::shuffle(order.begin(), order.end(), rng);
  if (by_length) {
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return seqs[a].inputs.size(0) > seqs[b].inputs.size(0); });
  }
  std::vector<std::vector<std::size_t>> batches;
  for (std::size_t begin = 0; begin < order.size(); begin += static_cast<std::size_t>(batch_size))
    batches.emplace_back(order.begin() + static_cast<std::ptrdiff_t>(begin),
                         order.begin() + static_cast<std::ptrdiff_t>(std::min(order.size(), begin + batch_size)));
  if (by_length) std::shuffle(batches.begin(), batches.end(), rng);
  return batches;
}

// bfloat16 autocast of the CPU matrix products (oneDNN, AVX-512 BF16) for the forward pass; the
// parameters, gradients, optimiser and loss stay float32 (mixed precision). Disabled: a no-op.
class Bf16Autocast {
 public:
  explicit Bf16Autocast(bool enabled) : enabled_(enabled) {
    if (!enabled_) return;
    at::autocast::set_autocast_cpu_dtype(at::kBFloat16);
    at::autocast::set_cpu_enabled(true);
  }
  ~Bf16Autocast() {
    if (!enabled_) return;
    at::autocast::set_cpu_enabled(false);
    at::autocast::clear_cache();  // the cached bf16 weights are stale after the optimiser step
  }
  Bf16Autocast(const Bf16Autocast&) = delete;
  Bf16Autocast& operator=(const Bf16Autocast&) = delete;

 private:
  bool enabled_;
};

// The cosine annealing of NetRecipe::anneal_from / anneal_to: 1 before it starts, then down to
// anneal_to at the last epoch. `epoch` counts finished epochs (0-based epoch about to run).
double anneal_factor(const NetRecipe& r, int epoch) {
  if (!(r.anneal_from > 0.0f && r.anneal_from < 1.0f)) return 1.0;
  const int start = static_cast<int>(std::floor(r.anneal_from * r.epochs));
  if (epoch < start || r.epochs <= start) return 1.0;
  const double t = static_cast<double>(epoch - start + 1) / (r.epochs - start);
  return r.anneal_to + (1.0 - r.anneal_to) * 0.5 * (1.0 + std::cos(M_PI * t));
}

struct StepResult {
  double loss = 0;
  std::int64_t frames = 0;  // valid frames of the batch
};

// One optimiser step on `batch` (spec §7.1-7.2): the recipe's input noise, forward, the loss over
// the valid frames concatenated, backward, gradient-norm clipping and Adam.
StepResult train_step(RecurrentBlock& model, torch::optim::Adam& optimizer, const NetRecipe& r, Batch& batch,
                      const LossContext& ctx, bool bf16) {
  for (const auto& noise : r.noise) {
    auto cols = batch.inputs.narrow(2, noise.begin, noise.end - noise.begin);
    cols.add_(torch::randn(cols.sizes()).to(batch.inputs.device()) * noise.sigma);
  }
  optimizer.zero_grad();
  torch::Tensor out;
  {
    const Bf16Autocast autocast(bf16);
    out = model->forward(batch.inputs, batch.init);
  }
  // The loss (and with it the FK of rnn7) in float32 whatever the forward ran in.
  auto pred = out.to(torch::kFloat32).view({-1, r.output_size}).index_select(0, batch.valid);
  auto loss = compute_loss(r, pred, batch.labels, ctx);
  loss.backward();
  torch::nn::utils::clip_grad_norm_(model->parameters(), r.grad_clip_norm);
  optimizer.step();
  return {loss.item<double>(), pred.size(0)};
}

struct Evaluation {
  double loss = 0;
  double metric = 0;
};

Evaluation evaluate(RecurrentBlock& model, const NetRecipe& r, const std::vector<Sequence>& seqs, int batch_size,
                    const LossContext& ctx, const torch::Device& device) {
  torch::NoGradGuard no_grad;
  model->eval();
  double loss_sum = 0, metric_sum = 0, frames = 0;
  for (std::size_t begin = 0; begin < seqs.size(); begin += batch_size) {
    std::vector<std::size_t> ids;
    for (std::size_t i = begin; i < std::min(seqs.size(), begin + batch_size); ++i) ids.push_back(i);
    auto batch = make_batch(seqs, ids, r, device);
    auto out = model->forward(batch.inputs, batch.init);
    auto pred = out.view({-1, r.output_size}).index_select(0, batch.valid);
    const double loss = compute_loss(r, pred, batch.labels, ctx).item<double>();
    const double n = static_cast<double>(pred.size(0));
    loss_sum += loss * n;
    metric_sum += compute_metric(r, pred, batch.labels, loss) * n;
    frames += n;
  }
  model->train();
  return {loss_sum / frames, metric_sum / frames};
}

torch::Tensor mean_shape_bones() {
  const auto body = body::BodyModel::default_body();
  auto bones = torch::empty({24, 3});
  for (int i = 0; i < 24; ++i)
    for (int k = 0; k < 3; ++k) bones[i][k] = body.bones()[i][k];
  return bones;
}

// Spec §7.4: pos_weight[k] = #(label 0) / #(label 1) over all training chunks.
torch::Tensor contact_pos_weight(const std::vector<Sequence>& train) {
  auto ones = torch::zeros({2}, torch::kFloat64), total = torch::zeros({2}, torch::kFloat64);
  for (const auto& s : train) {
    ones += s.labels.to(torch::kFloat64).sum(0);
    total += s.labels.size(0);
  }
  auto zeros = total - ones;
  if ((ones <= 0).any().item<bool>())
    throw Error(ErrorKind::kValue, "rnn8: a foot has no contact frame in the training data; pos_weight is undefined");
  return (zeros / ones).to(torch::kFloat32);
}

}  // namespace

bool cpu_has_bf16() noexcept {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx512bf16");
}

Precision resolve_precision(Precision precision) noexcept {
  if (precision != Precision::kAuto) return precision;
  return cpu_has_bf16() ? Precision::kBFloat16 : Precision::kFloat32;
}

std::string_view to_string(Precision precision) noexcept {
  switch (precision) {
    case Precision::kAuto: return "auto";
    case Precision::kFloat32: return "fp32";
    case Precision::kBFloat16: return "bf16";
  }
  return "?";
}

Precision parse_precision(std::string_view text) {
  if (text == "auto") return Precision::kAuto;
  if (text == "fp32") return Precision::kFloat32;
  if (text == "bf16") return Precision::kBFloat16;
  throw Error(ErrorKind::kUsage, "--precision: expected auto, fp32 or bf16, got '" + std::string(text) + "'");
}

void TrainOptions::validate() const {
  if (work_dir.empty()) throw Error(ErrorKind::kUsage, "train: expected a work directory, got none");
  if (batch_size <= 0) throw Error(ErrorKind::kValue, "--batch: expected > 0, got " + std::to_string(batch_size));
  if (validation_batch_size <= 0) throw Error(ErrorKind::kValue, "validation batch: expected > 0");
  if (clip_frames <= 0) throw Error(ErrorKind::kValue, "clip length: expected > 0, got " + std::to_string(clip_frames));
  if (threads <= 0) throw Error(ErrorKind::kValue, "--threads: expected > 0, got " + std::to_string(threads));
  if (epochs && *epochs <= 0) throw Error(ErrorKind::kValue, "--epochs: expected > 0, got " + std::to_string(*epochs));
  if (stop_after_epochs < 0) throw Error(ErrorKind::kValue, "--stop-after: expected >= 0");
  if (device != "cpu" && device != "cuda") throw Error(ErrorKind::kUsage, "--device: expected cpu or cuda, got '" + device + "'");
}

NetTrainResult train_network(const NetRecipe& recipe_in, const TrainingSet& data, const TrainOptions& options,
                             const ProgressCallback& progress) {
  options.validate();
  NetRecipe r = recipe_in;
  if (options.epochs) r.epochs = *options.epochs;
  r.validate();
  const std::string name(net_prefix(r.net));
  const torch::Device device = pick_device(options.device);
  set_threads(options.threads);
  const bool bf16 = device.is_cpu() && resolve_precision(options.precision) == Precision::kBFloat16;

  const auto train_samples = make_samples(r, data.train);
  const auto val_samples = make_samples(r, data.validation);
  if (train_samples.empty()) throw Error(ErrorKind::kMissing, name + ": no training samples (camera views or AMASS-like clips?)");
  if (val_samples.empty()) throw Error(ErrorKind::kMissing, name + ": no validation samples");
  const auto train_seqs = to_sequences(train_samples, r, options.clip_frames);
  const auto val_seqs = to_sequences(val_samples, r, 0);  // whole sequences (spec §7.1)

  LossContext ctx;
  if (r.loss == Loss::kRotationAndBoneFk) ctx.bones = mean_shape_bones().to(device);
  if (r.loss == Loss::kBceWithLogits) ctx.pos_weight = contact_pos_weight(train_seqs).to(device);

  // Everything random follows from the seed: weights now, then dropout and noise from the same
  // global generator, shuffling from its own engine.
  torch::manual_seed(options.seed);
  auto model = make_block(r);
  auto best = make_block(r);
  model->to(device);
  best->to(device);
  copy_parameters(model, best);
  torch::optim::Adam optimizer(model->parameters(),
                               torch::optim::AdamOptions(r.learning_rate).betas({0.9, 0.999}).eps(1e-8).weight_decay(0));
  std::mt19937_64 shuffle_rng(options.seed ^ 0x9e3779b97f4a7c15ULL);

  const fs::path dir = options.work_dir / name;
  fs::create_directories(dir);
  const fs::path checkpoint = dir / "checkpoint.pt";
  LoopState state;
  state.learning_rate = r.learning_rate;
  if (options.resume && fs::exists(checkpoint)) {
    state = load_checkpoint(checkpoint, r, model, best, optimizer);
    std::istringstream(state.shuffle_rng) >> shuffle_rng;
  }
  for (auto& group : optimizer.param_groups())
    static_cast<torch::optim::AdamOptions&>(group.options()).lr(state.learning_rate);

  const std::int64_t iterations_per_epoch =
      (static_cast<std::int64_t>(train_seqs.size()) + options.batch_size - 1) / options.batch_size;
  const std::int64_t validate_every = std::min<std::int64_t>(iterations_per_epoch, r.validate_every);
  model->train();
  int epochs_this_call = 0;
  while (state.epoch < r.epochs) {
    if (options.stop_after_epochs > 0 && epochs_this_call >= options.stop_after_epochs) break;
    const auto t0 = std::chrono::steady_clock::now();
    const double epoch_lr = state.learning_rate * anneal_factor(r, state.epoch);
    for (auto& group : optimizer.param_groups())
      static_cast<torch::optim::AdamOptions&>(group.options()).lr(epoch_lr);
    const auto batch_ids = shuffled_batches(train_seqs, options.batch_size, options.bucket_by_length, shuffle_rng);
    double loss_sum = 0, frame_sum = 0, epoch_val_loss_sum = 0;
    Evaluation last_val;
    for (std::int64_t b = 0; b < static_cast<std::int64_t>(batch_ids.size()); ++b) {
      auto batch = make_batch(train_seqs, batch_ids[static_cast<std::size_t>(b)], r, device);
      const StepResult result = train_step(model, optimizer, r, batch, ctx, bf16);
      loss_sum += result.loss * static_cast<double>(result.frames);
      frame_sum += static_cast<double>(result.frames);
      ++state.iteration;
      if (state.iteration % validate_every == 0) {
        last_val = evaluate(model, r, val_seqs, options.validation_batch_size, ctx, device);
        epoch_val_loss_sum += last_val.loss;
        if (last_val.metric < state.best_metric) {
          state.best_metric = last_val.metric;
          state.best_epoch = state.epoch + 1;
          copy_parameters(model, best);
        }
      }
    }
    ++state.epoch;
    ++epochs_this_call;
    if (r.plateau_patience > 0 && state.plateau.step(epoch_val_loss_sum, r.plateau_patience)) state.learning_rate *= 0.1;
    state.elapsed_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    state.history.push_back({state.epoch, loss_sum / frame_sum, last_val.loss, last_val.metric, epoch_lr,
                             state.elapsed_s});
    std::ostringstream rng_text;
    rng_text << shuffle_rng;
    state.shuffle_rng = rng_text.str();
    {
      const fs::path tmp = dir / "best.pt.tmp";
      torch::save(best, tmp.string());
      fs::rename(tmp, dir / "best.pt");
    }
    save_checkpoint(checkpoint, model, best, optimizer, state);
    write_epoch_csv(dir / "log.csv", state.history);
    write_learning_curve_svg(dir / "curve.svg", name + " (" + std::to_string(r.hidden_size) + " wide)",
                             r.metric == Metric::kMeanJointDistance ? "mean joint distance (m)" : "loss",
                             state.history);
    if (progress) {
      EpochReport report;
      report.net = r.net;
      report.epoch = state.epoch;
      report.epochs = r.epochs;
      report.train_loss = state.history.back().train_loss;
      report.validation_loss = last_val.loss;
      report.validation_metric = last_val.metric;
      report.best_metric = state.best_metric;
      report.learning_rate = state.history.back().learning_rate;
      report.elapsed_s = state.elapsed_s;
      progress(report);
    }
  }

  NetTrainResult result;
  result.net = r.net;
  result.epochs_done = state.epoch;
  result.finished = state.epoch >= r.epochs;
  result.best_metric = state.best_metric;
  result.best_epoch = state.best_epoch;
  result.elapsed_s = state.elapsed_s;
  result.train_samples = static_cast<std::int64_t>(train_seqs.size());
  result.validation_samples = static_cast<std::int64_t>(val_seqs.size());
  return result;
}

io::TensorMap best_weights(const NetRecipe& recipe, const fs::path& work_dir) {
  const fs::path path = work_dir / std::string(net_prefix(recipe.net)) / "best.pt";
  if (!fs::exists(path))
    throw Error(ErrorKind::kMissing, path.string() + ": no trained weights (train " +
                                         std::string(net_prefix(recipe.net)) + " first)");
  auto block = make_block(recipe);
  try {
    torch::load(block, path.string());
  } catch (const c10::Error& e) {
    throw Error(ErrorKind::kFormat, path.string() + ": expected " + std::string(net_prefix(recipe.net)) + " weights " +
                                        std::to_string(recipe.hidden_size) + " wide, could not load them");
  }
  check_loaded_shapes(block, recipe, path);
  return export_tensors(block, net_prefix(recipe.net));
}

io::TensorMap checkpoint_weights(const NetRecipe& recipe, const fs::path& work_dir) {
  const fs::path path = work_dir / std::string(net_prefix(recipe.net)) / "checkpoint.pt";
  if (!fs::exists(path)) throw Error(ErrorKind::kMissing, path.string() + ": no checkpoint");
  auto block = make_block(recipe);
  try {
    torch::serialize::InputArchive archive, model_archive;
    archive.load_from(path.string());
    archive.read("model", model_archive);
    block->load(model_archive);
  } catch (const c10::Error& e) {
    throw Error(ErrorKind::kFormat, path.string() + ": expected a checkpoint of " + std::string(net_prefix(recipe.net)) +
                                        " " + std::to_string(recipe.hidden_size) + " wide");
  }
  check_loaded_shapes(block, recipe, path);
  return export_tensors(block, net_prefix(recipe.net));
}

io::TensorMap initial_weights(const NetRecipe& recipe, std::uint64_t seed) {
  recipe.validate();
  torch::manual_seed(seed);
  auto block = make_block(recipe);
  return export_tensors(block, net_prefix(recipe.net));
}

std::vector<float> trainer_forward(const io::TensorMap& weights, std::string_view prefix,
                                   const std::vector<float>& inputs, int frames,
                                   const std::vector<float>* init_joints) {
  const std::string p(prefix);
  auto find = [&](const std::string& key) -> const io::Tensor& {
    auto it = weights.find(p + "." + key);
    if (it == weights.end()) throw Error(ErrorKind::kMissing, "weights: missing " + p + "." + key);
    return it->second;
  };
  const auto& w1 = find("linear1.weight");
  const auto& w2 = find("linear2.weight");
  const auto& whh = find("rnn.weight_hh_l0");
  if (w1.shape.size() != 2 || w2.shape.size() != 2 || whh.shape.size() != 2)
    throw Error(ErrorKind::kShape, p + ": expected 2-D linear and LSTM weights");
  const bool has_init = weights.count(p + ".init_net.0.weight") > 0;
  int layers = 0;
  while (weights.count(p + ".rnn.weight_hh_l" + std::to_string(layers))) ++layers;
  const int input_size = static_cast<int>(w1.shape[1]);
  const int output_size = static_cast<int>(w2.shape[0]);
  RecurrentBlock block(input_size, static_cast<int>(whh.shape[1]), output_size, layers, 0.0, has_init);
  import_tensors(block, weights, p);
  block->eval();
  if (inputs.size() != static_cast<std::size_t>(frames) * input_size)
    throw Error(ErrorKind::kShape, p + " forward: expected " + std::to_string(frames) + " x " +
                                       std::to_string(input_size) + " inputs, got " + std::to_string(inputs.size()));
  torch::NoGradGuard no_grad;
  auto x = torch::from_blob(const_cast<float*>(inputs.data()), {1, frames, input_size}, torch::kFloat32);
  torch::Tensor init;
  if (init_joints) {
    if (!has_init) throw Error(ErrorKind::kUsage, p + " forward: init joints given but the net has no init_net");
    if (init_joints->size() != kInitJoints)
      throw Error(ErrorKind::kShape, p + " forward: expected 69 init joints, got " + std::to_string(init_joints->size()));
    init = torch::from_blob(const_cast<float*>(init_joints->data()), {1, kInitJoints}, torch::kFloat32);
  }
  auto y = block->forward(x, init).contiguous();
  return std::vector<float>(y.data_ptr<float>(), y.data_ptr<float>() + y.numel());
}

struct TrainingStepper::Impl {
  bool bf16 = false;
  NetRecipe recipe;
  RecurrentBlock model{nullptr};
  std::unique_ptr<torch::optim::Adam> optimizer;
  LossContext ctx;
  std::vector<Sequence> seqs;
  std::vector<std::size_t> ids;
  std::int64_t frames = 0;
};

TrainingStepper::TrainingStepper(const NetRecipe& recipe, int batch_size, int chunk_frames, int threads,
                                 Precision precision, std::uint64_t seed)
    : impl_(std::make_unique<Impl>()) {
  impl_->bf16 = resolve_precision(precision) == Precision::kBFloat16;
  recipe.validate();
  if (batch_size <= 0 || chunk_frames <= 0 || threads <= 0)
    throw Error(ErrorKind::kValue, "TrainingStepper: expected a positive batch size, chunk length and thread count");
  set_threads(threads);
  torch::manual_seed(seed);
  Impl& m = *impl_;
  m.recipe = recipe;
  m.model = make_block(recipe);
  m.model->train();
  m.optimizer = std::make_unique<torch::optim::Adam>(
      m.model->parameters(), torch::optim::AdamOptions(recipe.learning_rate).betas({0.9, 0.999}).eps(1e-8));
  if (recipe.loss == Loss::kRotationAndBoneFk) m.ctx.bones = mean_shape_bones();
  if (recipe.loss == Loss::kBceWithLogits) m.ctx.pos_weight = torch::ones({2});
  for (int b = 0; b < batch_size; ++b) {
    Sequence s;
    s.inputs = torch::randn({chunk_frames, recipe.input_size});
    s.labels = recipe.loss == Loss::kBceWithLogits ? torch::bernoulli(torch::full({chunk_frames, recipe.output_size}, 0.5))
                                                   : torch::randn({chunk_frames, recipe.output_size});
    m.seqs.push_back(std::move(s));
    m.ids.push_back(static_cast<std::size_t>(b));
  }
  m.frames = static_cast<std::int64_t>(batch_size) * chunk_frames;
}

TrainingStepper::~TrainingStepper() = default;

double TrainingStepper::step() {
  Impl& m = *impl_;
  Batch batch = make_batch(m.seqs, m.ids, m.recipe, torch::kCPU);
  return train_step(m.model, *m.optimizer, m.recipe, batch, m.ctx, m.bf16).loss;
}

std::int64_t TrainingStepper::frames_per_step() const noexcept { return impl_->frames; }

}  // namespace robustcap::train
