#pragma once
// Per-network training recipes (spec §7.1-7.4) and the two configurations (`paper`, `small`).
//
// A recipe says what a network reads and learns from a TrainingClip, how it is augmented, which
// loss and validation metric it uses, and its optimiser schedule. The `paper` configuration is the
// authors' (widths of spec §3.3, epochs of spec §7.2); `small` keeps every recipe but narrows the
// networks and shortens the schedules so that all six train on a 2-core CPU in well under an hour.
#include <array>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/fusion/method_weights.h"
#include "robustcap/nn/method_constants.h"

namespace robustcap::train {

using fusion::Net;

enum class Loss : std::uint8_t {
  kMse,                   // mean squared error over all elements of the concatenated frames
  kMultiWindowVelocity,   // spec §7.3 (rnn3)
  kRotationAndBoneFk,     // spec §7.4: MSE(6D) + fk_weight * MSE(bone-FK joints) (rnn7)
  kBceWithLogits,         // spec §7.4 with pos_weight from the training labels (rnn8)
};

enum class Metric : std::uint8_t {
  kMeanJointDistance,  // mean Euclidean distance over 23 joints and all frames, metres (rnn2, rnn4)
  kLoss,               // the validation loss itself
};

// Which data a network trains on.
enum class Source : std::uint8_t {
  kRootFrame,    // one sample per clip (rnn2, rnn3, rnn7)
  kCameraViews,  // one sample per camera view of a clip (rnn4, rnn6)
  kAmassOnly,    // root-frame samples of AMASS-like clips only (rnn8)
};

// Gaussian input noise on the half-open input range [begin, end) (training only).
struct InputNoise {
  int begin = 0;
  int end = 0;
  float sigma = 0.0f;
};

struct NetRecipe {
  Net net = Net::kRnn2;
  int input_size = 0;             // fixed by the method (spec §3.4)
  int output_size = 0;
  int hidden_size = 512;          // H of linear1 and both LSTM layers
  int num_layers = 2;             // LSTM layers (the method always uses 2)
  float dropout = 0.4f;           // after linear1 and between LSTM layers (rnn7: 0.1)
  bool has_init_net = false;      // rnn2: chunks start from init_net(label of their first frame)
  Source source = Source::kRootFrame;
  Loss loss = Loss::kMse;
  Metric metric = Metric::kLoss;
  std::vector<InputNoise> noise;  // augmentation (spec §7.2)
  float learning_rate = 1e-3f;    // Adam (0.9, 0.999, 1e-8), no weight decay
  float grad_clip_norm = 1.0f;    // gradient-norm clipping
  int epochs = 100;
  int plateau_patience = 0;       // ReduceLROnPlateau(min, factor 0.1) patience; 0 = no scheduler
  // Camera nets: frames whose mean landmark confidence is at or below this do not count in the loss
  // or the validation metric (0 = every frame counts). The estimator runs rnn4 and rnn6 on real
  // keypoints only above conf_lo (spec §5.4 steps 5-6; below it the vision updater feeds them
  // reprojections), so those frames are not what the net is for; they still drive its state.
  float loss_min_confidence = 0.0f;
  float anneal_from = 0.0f;       // from this fraction of the epochs, cosine-anneal the lr (0 = never)
  float anneal_to = 0.05f;        //   down to this factor at the last epoch
  int validate_every = 20;        // V of spec §7.1 (validation every min(iterations/epoch, V))
  float velocity_scale = nn::method::kVelocityScale;  // 3: rnn3 label = root-frame velocity / velocity_scale
  float fk_weight = 100.0f;       // rnn7 bone-FK term weight

  // Throws robustcap::Error(kValue) naming the net and the field.
  void validate() const;
};

// kPaper: the authors' widths and epochs. kSmall: 64 wide (rnn4, rnn6 96), short schedules, for a
// laptop and for tests. kCpu: the bundled default model's recipe (models/README.md): the widths and
// schedules that give the best held-out accuracy within 2.5 hours on a 2-core CPU with bf16.
enum class Config : std::uint8_t { kPaper, kSmall, kCpu };
std::string_view to_string(Config config) noexcept;
// "paper" or "small"; throws robustcap::Error(kUsage) otherwise.
Config parse_config(std::string_view text);

inline constexpr std::array<Net, 6> kAllNets = {Net::kRnn2, Net::kRnn3, Net::kRnn4,
                                                Net::kRnn6, Net::kRnn7, Net::kRnn8};
// "rnn2" ... (the state-dict prefixes).
std::string_view net_prefix(Net net) noexcept;
// "rnn4" -> Net::kRnn4; throws robustcap::Error(kUsage) listing the valid names.
Net parse_net(std::string_view text);

// The recipe of `net` under `config` (spec §7.2; `small` narrows widths and epochs).
NetRecipe make_recipe(Net net, Config config);

}  // namespace robustcap::train
