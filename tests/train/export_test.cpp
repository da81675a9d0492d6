// The trainer's forward pass (libtorch) and the runtime's nn::step agree on the same weights, and
// the exported file is what the runtime loads.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "robustcap/base/error.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/safetensors.h"
#include "robustcap/nn/recurrent_net.h"
#include "robustcap/train/recipe.h"
#include "robustcap/train/trainer.h"
#include "train_support.h"

namespace robustcap::train {
namespace {

std::vector<float> random_inputs(int frames, int width, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  std::vector<float> v(static_cast<std::size_t>(frames) * width);
  for (auto& x : v) x = normal(rng);
  return v;
}

// Runtime outputs of one sequence, frame by frame.
std::vector<float> runtime_forward(const io::TensorMap& weights, std::string_view prefix, const std::vector<float>& in,
                                   int frames, const std::vector<float>* init) {
  const auto net = nn::RecurrentNet::from_tensors(weights, prefix);
  nn::RecurrentState state(net);
  if (init) nn::set_state_from_init_net(net, state, *init);
  std::vector<float> out(static_cast<std::size_t>(frames) * net.output_size());
  for (int t = 0; t < frames; ++t) {
    nn::step(net, state, std::span<const float>(in).subspan(static_cast<std::size_t>(t) * net.input_size(), net.input_size()),
             std::span<float>(out).subspan(static_cast<std::size_t>(t) * net.output_size(), net.output_size()));
  }
  return out;
}

double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  EXPECT_EQ(a.size(), b.size());
  double worst = 0;
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) worst = std::max(worst, std::abs(double(a[i]) - b[i]));
  return worst;
}

class ExportEquivalence : public ::testing::TestWithParam<Net> {};

TEST_P(ExportEquivalence, RuntimeStepEqualsTrainerForward) {
  NetRecipe recipe = make_recipe(GetParam(), Config::kSmall);
  recipe.hidden_size = 48;
  // Trained-like weights: the default init scaled up so that gates saturate and the state carries
  // information over the sequence (a near-zero LSTM would hide ordering bugs).
  auto weights = initial_weights(recipe, 5);
  for (auto& [name, t] : weights)
    if (name.find("weight_hh") != std::string::npos || name.find("weight_ih") != std::string::npos)
      for (auto& v : t.values) v *= 3.0f;
  constexpr int kFrames = 90;
  const auto in = random_inputs(kFrames, recipe.input_size, 17);
  const std::string prefix(net_prefix(recipe.net));
  const auto expected = trainer_forward(weights, prefix, in, kFrames);
  const auto got = runtime_forward(weights, prefix, in, kFrames, nullptr);
  EXPECT_LT(max_abs_diff(expected, got), 1e-5) << prefix;
  // The outputs must vary over time, or the comparison proves little.
  double spread = 0;
  for (int t = 1; t < kFrames; ++t) spread = std::max(spread, std::abs(double(expected[t * recipe.output_size]) - expected[0]));
  EXPECT_GT(spread, 1e-3);
}

INSTANTIATE_TEST_SUITE_P(AllNets, ExportEquivalence, ::testing::ValuesIn(kAllNets),
                         [](const auto& info) { return std::string(net_prefix(info.param)); });

// The bundled default model (models/default.safetensors, what `robustcap run` and `demo` load):
// the runtime's step equals the trainer's forward pass on it, every net, over a sequence.
class DefaultModelEquivalence : public ::testing::TestWithParam<Net> {};

TEST_P(DefaultModelEquivalence, RuntimeStepEqualsTrainerForward) {
  const auto file = io::read_safetensors(std::string(ROBUSTCAP_SOURCE_DIR) + "/models/default.safetensors");
  const std::string prefix(net_prefix(GetParam()));
  const auto net = nn::RecurrentNet::from_tensors(file.tensors, prefix);
  constexpr int kFrames = 60;
  const auto in = random_inputs(kFrames, net.input_size(), 23);
  const auto expected = trainer_forward(file.tensors, prefix, in, kFrames);
  const auto got = runtime_forward(file.tensors, prefix, in, kFrames, nullptr);
  EXPECT_LT(max_abs_diff(expected, got), 1e-5) << prefix;
}

INSTANTIATE_TEST_SUITE_P(AllNets, DefaultModelEquivalence, ::testing::ValuesIn(kAllNets),
                         [](const auto& info) { return std::string(net_prefix(info.param)); });

TEST(Export, InitNetStateMatchesRuntimeFeedback) {
  NetRecipe recipe = make_recipe(Net::kRnn2, Config::kSmall);
  recipe.hidden_size = 40;
  const auto weights = initial_weights(recipe, 9);
  constexpr int kFrames = 60;
  const auto in = random_inputs(kFrames, recipe.input_size, 3);
  const auto init = random_inputs(1, 69, 4);
  const auto expected = trainer_forward(weights, "rnn2", in, kFrames, &init);
  const auto got = runtime_forward(weights, "rnn2", in, kFrames, &init);
  EXPECT_LT(max_abs_diff(expected, got), 1e-5);
  // And the init really changes the output (the init_net path is exercised).
  const auto zero_start = trainer_forward(weights, "rnn2", in, kFrames);
  EXPECT_GT(max_abs_diff(expected, zero_start), 1e-4);
}

TEST(Export, AuthorsNamesAndShapesLoadInTheRuntime) {
  testing::TempDir dir("export");
  io::TensorMap all;
  for (Net net : kAllNets) {
    NetRecipe recipe = make_recipe(net, Config::kSmall);
    auto w = initial_weights(recipe, 1);
    all.merge(w);
  }
  // Spec §3.5 names, e.g. with the small rnn2 (H = 64): linear1 [64, 72], init_net.4 [256, 128].
  ASSERT_TRUE(all.count("rnn2.linear1.weight"));
  EXPECT_EQ(all.at("rnn2.linear1.weight").shape, (std::vector<std::int64_t>{64, 72}));
  EXPECT_EQ(all.at("rnn2.rnn.weight_ih_l1").shape, (std::vector<std::int64_t>{256, 64}));
  EXPECT_EQ(all.at("rnn2.init_net.4.weight").shape, (std::vector<std::int64_t>{256, 128}));
  EXPECT_EQ(all.at("rnn4.linear1.weight").shape, (std::vector<std::int64_t>{96, 171}));
  EXPECT_EQ(all.at("rnn8.linear2.bias").shape, (std::vector<std::int64_t>{2}));
  EXPECT_EQ(all.size(), 6u * 12u + 6u);  // 8 LSTM + 4 linear tensors per net, 6 init_net tensors
  EXPECT_EQ(fusion::MethodWeights::check(all), "");
  const auto path = dir.path() / "model.safetensors";
  io::write_safetensors(path, all);
  const auto loaded = fusion::MethodWeights::load(path);
  EXPECT_EQ(loaded.width(Net::kRnn2), 64);
  EXPECT_EQ(loaded.width(Net::kRnn4), 96);
  EXPECT_EQ(loaded.width(Net::kRnn6), 96);
}

TEST(Export, PaperWidthsMatchTheAuthorsParameterCounts) {
  // Spec §3.5: rnn2 6,935,621; rnn3 4,276,739; rnn7 4,349,072; rnn8 4,276,226 parameters.
  const std::map<Net, std::int64_t> expected = {
      {Net::kRnn2, 6935621}, {Net::kRnn3, 4276739}, {Net::kRnn7, 4349072}, {Net::kRnn8, 4276226}};
  for (const auto& [net, count] : expected) {
    const auto weights = initial_weights(make_recipe(net, Config::kPaper), 1);
    std::int64_t n = 0;
    for (const auto& [name, t] : weights) n += t.numel();
    EXPECT_EQ(n, count) << net_prefix(net);
  }
}

TEST(Export, TrainerForwardRejectsMissingTensorsAndBadInput) {
  NetRecipe recipe = make_recipe(Net::kRnn3, Config::kSmall);
  recipe.hidden_size = 8;
  auto weights = initial_weights(recipe, 1);
  std::vector<float> in(10 * 141, 0.0f);
  EXPECT_THROW(trainer_forward(weights, "rnn3", std::vector<float>(10 * 140), 10), Error);
  auto missing = weights;
  missing.erase("rnn3.rnn.bias_hh_l1");
  EXPECT_THROW(trainer_forward(missing, "rnn3", in, 10), Error);
  std::vector<float> init(69, 0.0f);
  EXPECT_THROW(trainer_forward(weights, "rnn3", in, 10, &init), Error);  // rnn3 has no init_net
}

}  // namespace
}  // namespace robustcap::train
