// Per-network recipes of spec §7.2 and the `paper` / `small` configurations.
#include "robustcap/train/recipe.h"

#include <algorithm>
#include <string>

#include "robustcap/base/error.h"
#include "robustcap/nn/method_constants.h"

namespace robustcap::train {
namespace {

// Input layout offsets of spec §3.4.
constexpr int kInertialEnd = nn::method::kImuFloats;  // [a, o]
constexpr int kJointsWidth = nn::method::kJointFloats;
constexpr int kLandmarksWidth = nn::method::kLandmarkFloats;

struct SmallShape {
  int hidden_size;
  int epochs;
};

// `small`: narrow enough for a 2-core CPU; epochs scaled down from the paper's schedule while keeping
// their proportions roughly (the nets with a plateau scheduler keep it).
SmallShape small_shape(Net net) {
  switch (net) {
    case Net::kRnn2: return {64, 40};
    case Net::kRnn3: return {64, 40};
    case Net::kRnn4: return {96, 40};
    case Net::kRnn6: return {96, 30};
    case Net::kRnn7: return {64, 30};
    case Net::kRnn8: return {64, 20};
  }
  return {64, 20};
}

// `cpu`: the default model's recipe. Widths and epochs are what fit the 2.5-hour budget of a 2-core
// CPU (with bf16) on the augmented CMU corpus (scripts/train_default_model.sh) with the best
// held-out accuracy: the joint networks, which set the pose, are the widest.
struct CpuShape {
  int hidden_size;
  int epochs;
};
CpuShape cpu_shape(Net net) {
  switch (net) {
    case Net::kRnn2: return {256, 30};
    case Net::kRnn3: return {128, 25};
    case Net::kRnn4: return {384, 50};
    case Net::kRnn6: return {192, 25};
    case Net::kRnn7: return {256, 30};
    case Net::kRnn8: return {128, 12};
  }
  return {128, 10};
}

}  // namespace

std::string_view to_string(Config config) noexcept {
  switch (config) {
    case Config::kPaper: return "paper";
    case Config::kSmall: return "small";
    case Config::kCpu: return "cpu";
  }
  return "?";
}

Config parse_config(std::string_view text) {
  if (text == "paper") return Config::kPaper;
  if (text == "small") return Config::kSmall;
  if (text == "cpu") return Config::kCpu;
  throw Error(ErrorKind::kUsage, "--config: expected paper, small or cpu, got '" + std::string(text) + "'");
}

std::string_view net_prefix(Net net) noexcept {
  switch (net) {
    case Net::kRnn2: return "rnn2";
    case Net::kRnn3: return "rnn3";
    case Net::kRnn4: return "rnn4";
    case Net::kRnn6: return "rnn6";
    case Net::kRnn7: return "rnn7";
    case Net::kRnn8: return "rnn8";
  }
  return "rnn?";
}

Net parse_net(std::string_view text) {
  for (Net net : kAllNets) {
    if (net_prefix(net) == text) return net;
  }
  throw Error(ErrorKind::kUsage,
              "network: expected one of rnn2, rnn3, rnn4, rnn6, rnn7, rnn8, got '" + std::string(text) + "'");
}

NetRecipe make_recipe(Net net, Config config) {
  NetRecipe r;
  r.net = net;
  switch (net) {
    case Net::kRnn2:  // RNN-P1: inertial joints, root frame
      r.input_size = kInertialEnd;
      r.output_size = kJointsWidth;
      r.hidden_size = 512;
      r.has_init_net = true;
      r.metric = Metric::kMeanJointDistance;
      r.epochs = 150;
      break;
    case Net::kRnn3:  // root velocity, root frame, / vel_scale
      r.input_size = kInertialEnd + kJointsWidth;
      r.output_size = 3;
      r.hidden_size = 512;
      r.loss = Loss::kMultiWindowVelocity;
      r.noise = {{kInertialEnd, kInertialEnd + kJointsWidth, 0.04f}};
      r.epochs = 200;
      break;
    case Net::kRnn4:  // RNN-P2: visual joints, camera frame
      r.input_size = kInertialEnd + kLandmarksWidth;
      r.output_size = kJointsWidth;
      r.hidden_size = 1280;
      r.source = Source::kCameraViews;
      r.metric = Metric::kMeanJointDistance;
      r.learning_rate = 1e-4f;
      r.epochs = 200;
      r.validate_every = 60;
      break;
    case Net::kRnn6:  // RNN-T3: camera-frame root position
      r.input_size = kInertialEnd + kLandmarksWidth + kJointsWidth;
      r.output_size = 3;
      r.hidden_size = 1024;
      r.source = Source::kCameraViews;
      r.noise = {{kInertialEnd + kLandmarksWidth, kInertialEnd + kLandmarksWidth + kJointsWidth, 0.03f}};
      r.epochs = 100;
      r.plateau_patience = 5;
      r.validate_every = 60;
      break;
    case Net::kRnn7:  // RNN-P3: 24 root-frame global rotations, 6D
      r.input_size = kInertialEnd + kJointsWidth;
      r.output_size = 24 * 6;
      r.hidden_size = 512;
      r.dropout = 0.1f;
      r.loss = Loss::kRotationAndBoneFk;
      r.noise = {{0, kInertialEnd + kJointsWidth, 0.03f}};
      r.epochs = 120;
      r.plateau_patience = 5;
      break;
    case Net::kRnn8:  // foot contact logits, AMASS only
      r.input_size = kInertialEnd + kJointsWidth;
      r.output_size = 2;
      r.hidden_size = 512;
      r.source = Source::kAmassOnly;
      r.loss = Loss::kBceWithLogits;
      r.noise = {{kInertialEnd, kInertialEnd + kJointsWidth, 0.03f}};
      r.epochs = 80;
      r.plateau_patience = 10;
      break;
  }
  if (config == Config::kCpu) {
    const CpuShape s = cpu_shape(net);
    r.hidden_size = s.hidden_size;
    r.epochs = s.epochs;
    // One schedule for all: the paper's lr (rnn4 too: its 1e-4 is for 200 epochs on far more data),
    // cosine-annealed over the last 40% of the epochs; plateau waits shortened to match.
    r.learning_rate = 1e-3f;
    r.anneal_from = 0.6f;
    r.anneal_to = 0.05f;
    // The camera nets learn from the frames the estimator runs them on (c > conf_lo = 0.7).
    if (r.source == Source::kCameraViews) r.loss_min_confidence = 0.7f;
    // rnn4 underfits at 0.4 within this schedule (its training loss stays above the validation
    // loss); 0.1 as rnn7 (2.7% lower held-out error after 5 epochs).
    if (r.net == Net::kRnn4) r.dropout = 0.1f;
    if (r.plateau_patience > 0) r.plateau_patience = std::min(r.plateau_patience, 4);
  }
  if (config == Config::kSmall) {
    const SmallShape s = small_shape(net);
    r.hidden_size = s.hidden_size;
    r.epochs = s.epochs;
    // The shorter schedule leaves no room for a 10-epoch wait.
    if (r.plateau_patience > 0) r.plateau_patience = std::min(r.plateau_patience, 5);
  }
  return r;
}

void NetRecipe::validate() const {
  const std::string name(net_prefix(net));
  auto fail = [&](const std::string& what) { throw Error(ErrorKind::kValue, name + " recipe: " + what); };
  if (input_size <= 0 || output_size <= 0) fail("input and output sizes must be positive");
  if (hidden_size <= 0) fail("width must be positive, got " + std::to_string(hidden_size));
  if (num_layers != 2) fail("expected 2 LSTM layers, got " + std::to_string(num_layers));
  if (!(dropout >= 0.0f && dropout < 1.0f)) fail("dropout must be in [0, 1), got " + std::to_string(dropout));
  if (!(learning_rate > 0.0f)) fail("learning rate must be positive");
  if (!(grad_clip_norm > 0.0f)) fail("gradient clip norm must be positive");
  if (epochs <= 0) fail("epochs must be positive, got " + std::to_string(epochs));
  if (plateau_patience < 0) fail("plateau patience must be >= 0");
  if (!(loss_min_confidence >= 0.0f && loss_min_confidence < 1.0f))
    fail("loss_min_confidence must be in [0, 1), got " + std::to_string(loss_min_confidence));
  if (loss_min_confidence > 0.0f && source != Source::kCameraViews) fail("loss_min_confidence needs keypoint inputs");
  if (!(anneal_from >= 0.0f && anneal_from < 1.0f)) fail("anneal_from must be in [0, 1), got " + std::to_string(anneal_from));
  if (!(anneal_to > 0.0f && anneal_to <= 1.0f)) fail("anneal_to must be in (0, 1], got " + std::to_string(anneal_to));
  if (validate_every <= 0) fail("validate_every must be positive");
  if (has_init_net && output_size != nn::method::kInitNetInput) fail("init_net needs a 69-wide joint label");
  if (loss == Loss::kRotationAndBoneFk && output_size != nn::method::kGlobal6dFloats)
    fail("bone-FK loss needs 144 outputs");
  for (const auto& n : noise) {
    if (n.begin < 0 || n.end > input_size || n.begin >= n.end || n.sigma < 0)
      fail("noise range [" + std::to_string(n.begin) + "," + std::to_string(n.end) + ") is outside the input");
  }
}

}  // namespace robustcap::train
