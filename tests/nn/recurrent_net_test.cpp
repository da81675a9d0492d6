// RecurrentNet against PyTorch (tests/fixtures/make_lstm_fixtures.py), state semantics, and the
// loader's one-error listing of malformed tensor sets.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "nn/kernel_test_inputs.h"
#include "robustcap/base/error.h"
#include "robustcap/io/npy.h"
#include "robustcap/nn/block_shape.h"
#include "robustcap/nn/kernel_path.h"
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::nn {
namespace {

struct Fixture {
  io::TensorMap tensors;  // "net.linear1.weight", ...
  int steps = 0;
  int input_size = 0;
  int output_size = 0;
  std::vector<float> inputs;   // [steps, input_size]
  std::vector<float> outputs;  // [steps, output_size]
  int feedback_step = -1;
  std::vector<float> feedback_joints;
  std::vector<float> final_h, final_c;  // [layers, H]
};

Fixture load_fixture(const std::string& name) {
  const auto path = std::filesystem::path(ROBUSTCAP_TEST_DATA_DIR) / "nn" / name;
  const io::NpzFile npz = io::read_npz(path);
  Fixture f;
  for (const auto& [key, array] : npz.entries()) {
    if (key.rfind("net.", 0) != 0) continue;
    io::Tensor t;
    t.shape = array.shape;
    t.values = array.to_f32(key);
    f.tensors[key] = std::move(t);
  }
  const auto& inputs = npz.at_shape("inputs", {-1, -1});
  f.steps = static_cast<int>(inputs.shape[0]);
  f.input_size = static_cast<int>(inputs.shape[1]);
  f.inputs = inputs.to_f32("inputs");
  const auto& outputs = npz.at_shape("outputs", {f.steps, -1});
  f.output_size = static_cast<int>(outputs.shape[1]);
  f.outputs = outputs.to_f32("outputs");
  f.feedback_step = static_cast<int>(npz.at("feedback_step").scalar("feedback_step"));
  f.feedback_joints = npz.at("feedback_joints").to_f32("feedback_joints");
  f.final_h = npz.f32("final_h", {-1, -1});
  f.final_c = npz.f32("final_c", {-1, -1});
  return f;
}

// Runs the fixture's sequence; returns all outputs, leaves the final state in `state`.
std::vector<float> run_sequence(const RecurrentNet& net, RecurrentState& state, const Fixture& f) {
  std::vector<float> outputs(static_cast<std::size_t>(f.steps) * f.output_size);
  for (int t = 0; t < f.steps; ++t) {
    if (t == f.feedback_step) set_state_from_init_net(net, state, f.feedback_joints);
    step(net, state, std::span<const float>(f.inputs.data() + t * f.input_size, f.input_size),
         std::span<float>(outputs.data() + t * f.output_size, f.output_size));
  }
  return outputs;
}

using test::supported_paths;

class TorchFixture : public ::testing::TestWithParam<const char*> {};

TEST_P(TorchFixture, MatchesPytorchOnEveryKernelPath) {
  const Fixture f = load_fixture(GetParam());
  const RecurrentNet net = RecurrentNet::from_tensors(f.tensors, "net");
  EXPECT_EQ(net.input_size(), f.input_size);
  EXPECT_EQ(net.output_size(), f.output_size);
  EXPECT_EQ(net.num_layers(), 2);
  EXPECT_EQ(net.has_init_net(), f.feedback_step >= 0);
  std::int64_t parameters = 0;
  for (const auto& [k, t] : f.tensors) parameters += t.numel();
  EXPECT_EQ(net.parameter_count(), parameters);
  const int h = net.hidden_size();
  ASSERT_EQ(f.final_h.size(), static_cast<std::size_t>(2 * h));

  const KernelPath before = active_kernel_path();
  std::vector<float> portable_outputs;
  for (KernelPath path : supported_paths()) {
    SCOPED_TRACE(std::string(to_string(path)));
    set_kernel_path(path);
    RecurrentState state(net);
    const auto outputs = run_sequence(net, state, f);
    for (std::size_t i = 0; i < outputs.size(); ++i) {
      ASSERT_NEAR(outputs[i], f.outputs[i], 1e-5) << "step " << i / f.output_size << " output " << i % f.output_size;
    }
    for (int l = 0; l < 2; ++l) {
      for (int j = 0; j < h; ++j) {
        ASSERT_NEAR(state.h(l)[j], f.final_h[l * h + j], 1e-5) << "h layer " << l << " unit " << j;
        ASSERT_NEAR(state.c(l)[j], f.final_c[l * h + j], 1e-5) << "c layer " << l << " unit " << j;
      }
    }
    if (path == KernelPath::kPortable) {
      portable_outputs = outputs;
    } else {
      EXPECT_EQ(std::memcmp(outputs.data(), portable_outputs.data(), outputs.size() * sizeof(float)), 0)
          << "not bit-identical to the portable path";
    }
  }
  set_kernel_path(before);
}

INSTANTIATE_TEST_SUITE_P(Widths, TorchFixture, ::testing::Values("lstm_h16.npz", "lstm_h45.npz", "lstm_h96.npz"));

TEST(RecurrentState, FeedbackChangesTheTrajectory) {
  // Guards the fixture itself: without the init_net feedback the outputs after it must differ.
  Fixture f = load_fixture("lstm_h45.npz");
  ASSERT_GE(f.feedback_step, 1);
  const RecurrentNet net = RecurrentNet::from_tensors(f.tensors, "net");
  RecurrentState state(net);
  f.feedback_step = -1;
  const auto outputs = run_sequence(net, state, f);
  const std::size_t after = static_cast<std::size_t>(11) * f.output_size;
  double max_diff = 0.0;
  for (std::size_t i = after; i < outputs.size(); ++i) max_diff = std::max(max_diff, double(std::abs(outputs[i] - f.outputs[i])));
  EXPECT_GT(max_diff, 1e-3);
}

TEST(RecurrentState, InitNetMapsZToHThenC) {
  const Fixture f = load_fixture("lstm_h45.npz");
  const RecurrentNet net = RecurrentNet::from_tensors(f.tensors, "net");
  RecurrentState state(net);
  set_state_from_init_net(net, state, f.feedback_joints);
  // Reference z in double from the raw tensors.
  std::vector<double> x(f.feedback_joints.begin(), f.feedback_joints.end());
  for (int k : {0, 2, 4}) {
    const auto& w = f.tensors.at("net.init_net." + std::to_string(k) + ".weight");
    const auto& b = f.tensors.at("net.init_net." + std::to_string(k) + ".bias");
    std::vector<double> y(w.shape[0]);
    for (std::size_t r = 0; r < y.size(); ++r) {
      double s = b.values[r];
      for (std::size_t c = 0; c < x.size(); ++c) s += double(w.values[r * x.size() + c]) * x[c];
      y[r] = k < 4 ? std::max(s, 0.0) : s;
    }
    x = y;
  }
  const int h = net.hidden_size();
  ASSERT_EQ(x.size(), static_cast<std::size_t>(4 * h));
  for (int l = 0; l < 2; ++l) {
    for (int j = 0; j < h; ++j) {
      EXPECT_NEAR(state.h(l)[j], x[l * h + j], 1e-5);
      EXPECT_NEAR(state.c(l)[j], x[(2 + l) * h + j], 1e-5);
    }
  }
}

TEST(RecurrentState, ResetGivesZeroStateAndFreshOutputs) {
  const Fixture f = load_fixture("lstm_h45.npz");
  const RecurrentNet net = RecurrentNet::from_tensors(f.tensors, "net");
  RecurrentState state(net);
  std::vector<float> first(net.output_size()), again(net.output_size());
  const std::span<const float> in0(f.inputs.data(), f.input_size);
  step(net, state, in0, first);
  for (int t = 1; t < 6; ++t) step(net, state, std::span<const float>(f.inputs.data() + t * f.input_size, f.input_size), again);
  set_state_from_init_net(net, state, f.feedback_joints);
  state.reset();
  for (int l = 0; l < net.num_layers(); ++l) {
    for (float v : state.h(l)) ASSERT_EQ(v, 0.0f);
    for (float v : state.c(l)) ASSERT_EQ(v, 0.0f);
  }
  step(net, state, in0, again);
  EXPECT_EQ(std::memcmp(first.data(), again.data(), first.size() * sizeof(float)), 0);
}

TEST(RecurrentState, TwoStatesOnOneNetAreIndependent) {
  const Fixture f = load_fixture("lstm_h96.npz");
  const RecurrentNet net = RecurrentNet::from_tensors(f.tensors, "net");
  const RecurrentNet shared = net;  // copies share the weights
  EXPECT_EQ(&shared.impl(), &net.impl());

  // Alone: the torch sequence. Interleaved with a second stream fed other inputs, stream A must
  // still produce exactly the same bits.
  RecurrentState alone(net);
  const auto reference = run_sequence(net, alone, f);
  RecurrentState a(net), b(shared);
  std::vector<float> out_a(f.output_size), out_b(f.output_size), in_b(f.input_size);
  for (int t = 0; t < f.steps; ++t) {
    for (int i = 0; i < f.input_size; ++i) in_b[i] = -f.inputs[t * f.input_size + i] * 0.5f;
    if (t == f.feedback_step) set_state_from_init_net(net, a, f.feedback_joints);
    step(shared, b, in_b, out_b);
    step(net, a, std::span<const float>(f.inputs.data() + t * f.input_size, f.input_size), out_a);
    ASSERT_EQ(std::memcmp(out_a.data(), reference.data() + t * f.output_size, out_a.size() * sizeof(float)), 0) << t;
  }
  EXPECT_NE(std::memcmp(a.h(1).data(), b.h(1).data(), net.hidden_size() * sizeof(float)), 0);
}

TEST(RecurrentState, CopyIsASnapshot) {
  const Fixture f = load_fixture("lstm_h16.npz");
  const RecurrentNet net = RecurrentNet::from_tensors(f.tensors, "net");
  RecurrentState state(net);
  std::vector<float> out(f.output_size), out_copy(f.output_size);
  for (int t = 0; t < 5; ++t) step(net, state, std::span<const float>(f.inputs.data() + t * f.input_size, f.input_size), out);
  RecurrentState copy = state;
  const std::span<const float> in(f.inputs.data() + 5 * f.input_size, f.input_size);
  step(net, state, in, out);
  step(net, copy, in, out_copy);
  EXPECT_EQ(std::memcmp(out.data(), out_copy.data(), out.size() * sizeof(float)), 0);
}

TEST(StepBatch, SameBitsAsOneStepPerStream) {
  const Fixture f = load_fixture("lstm_h45.npz");
  const RecurrentNet net = RecurrentNet::from_tensors(f.tensors, "net");
  const KernelPath before = active_kernel_path();
  for (KernelPath path : supported_paths()) {
    set_kernel_path(path);
    for (int streams : {1, 3, kMaxStepBatch + 3}) {
      SCOPED_TRACE(std::string(to_string(path)) + " streams " + std::to_string(streams));
      std::vector<RecurrentState> batched, single;
      for (int b = 0; b < streams; ++b) {
        batched.emplace_back(net);
        single.emplace_back(net);
      }
      std::vector<RecurrentState*> pointers;
      for (auto& s : batched) pointers.push_back(&s);
      std::vector<float> in(streams * f.input_size), out(streams * f.output_size), out_single(f.output_size);
      for (int t = 0; t < 8; ++t) {
        for (int b = 0; b < streams; ++b) {
          for (int i = 0; i < f.input_size; ++i) {
            in[b * f.input_size + i] = f.inputs[((t + b) % f.steps) * f.input_size + i] * (1.0f + 0.1f * b);
          }
        }
        if (t == 4) {  // streams diverge in state too
          set_state_from_init_net(net, batched[0], f.feedback_joints);
          set_state_from_init_net(net, single[0], f.feedback_joints);
        }
        step_batch(net, pointers, in, out);
        for (int b = 0; b < streams; ++b) {
          step(net, single[b], std::span<const float>(in.data() + b * f.input_size, f.input_size), out_single);
          ASSERT_EQ(std::memcmp(out_single.data(), out.data() + b * f.output_size, f.output_size * sizeof(float)), 0)
              << "step " << t << " stream " << b;
        }
      }
      for (int b = 0; b < streams; ++b) {
        ASSERT_EQ(std::memcmp(batched[b].c(1).data(), single[b].c(1).data(), net.hidden_size() * sizeof(float)), 0);
      }
    }
  }
  set_kernel_path(before);
}

TEST(BlockShape, PaperParameterCountsMatchSpec) {
  // spec §3.5: rnn2 6,935,621; rnn3 4,276,739; rnn4 26,543,429; rnn6 17,043,459; rnn7 4,349,072;
  // rnn8 4,276,226; total 63,424,546.
  const std::vector<std::int64_t> expected{6935621, 4276739, 26543429, 17043459, 4349072, 4276226};
  const auto shapes = paper_block_shapes();
  ASSERT_EQ(shapes.size(), expected.size());
  std::int64_t total = 0;
  for (std::size_t i = 0; i < shapes.size(); ++i) {
    EXPECT_EQ(parameter_count(shapes[i].shape), expected[i]) << shapes[i].name;
    total += parameter_count(shapes[i].shape);
  }
  EXPECT_EQ(total, 63424546);
  // The loaded net agrees (rnn2: the only one with init_net).
  const RecurrentNet rnn2 = RecurrentNet::from_tensors(random_block_tensors(shapes[0].shape, "rnn2", 1), "rnn2");
  EXPECT_EQ(rnn2.parameter_count(), 6935621);
  EXPECT_EQ(rnn2.hidden_size(), 512);
  EXPECT_EQ(rnn2.init_input_size(), 69);
  EXPECT_GE(rnn2.step_bytes(), (6935621 - 69 * 512 - 512 - 512 * 1024 - 1024 - 2048 * 1024 - 2048 - 4 * 2048) * 4);
}

// ---------------------------------------------------------------------------------------------
// Malformed tensor sets.

io::TensorMap small_net(const std::string& prefix) {
  return random_block_tensors(BlockShape{7, 16, 5, 2, {9, 8, 12}}, prefix, 77);
}

std::string load_error(const io::TensorMap& tensors, std::string_view prefix, ErrorKind* kind = nullptr) {
  try {
    RecurrentNet::from_tensors(tensors, prefix);
  } catch (const Error& e) {
    if (kind) *kind = e.kind();
    return e.what();
  }
  return "";
}

TEST(RecurrentNetLoad, EmptyPrefixUsesBareNamesAndOtherPrefixesAreIgnored) {
  io::TensorMap tensors = small_net("");
  const RecurrentNet bare = RecurrentNet::from_tensors(tensors, "");
  EXPECT_EQ(bare.hidden_size(), 16);
  EXPECT_TRUE(bare.has_init_net());
  io::TensorMap two = small_net("rnn2");
  auto other = small_net("rnn3");
  two.insert(other.begin(), other.end());
  EXPECT_EQ(RecurrentNet::from_tensors(two, "rnn2").input_size(), 7);
  // "rnn" is not a prefix of "rnn2.*" names in the state-dict sense.
  EXPECT_NE(load_error(two, "rnn"), "");
}

TEST(RecurrentNetLoad, NoInitNetIsFine) {
  const RecurrentNet net = RecurrentNet::from_tensors(random_block_tensors({7, 16, 5, 2, {}}, "x", 1), "x");
  EXPECT_FALSE(net.has_init_net());
  EXPECT_EQ(net.init_input_size(), 0);
}

TEST(RecurrentNetLoad, MissingTensorNamedWithExpectedShape) {
  io::TensorMap tensors = small_net("rnn2");
  tensors.erase("rnn2.rnn.bias_hh_l1");
  ErrorKind kind{};
  const std::string message = load_error(tensors, "rnn2", &kind);
  EXPECT_EQ(kind, ErrorKind::kMissing);
  EXPECT_NE(message.find("missing rnn2.rnn.bias_hh_l1 (expected [64])"), std::string::npos) << message;
}

TEST(RecurrentNetLoad, MisshapedTensorSaysExpectedAndGot) {
  io::TensorMap tensors = small_net("rnn2");
  tensors["rnn2.rnn.weight_hh_l1"] = io::Tensor{{64, 17}, std::vector<float>(64 * 17, 0.1f)};
  ErrorKind kind{};
  const std::string message = load_error(tensors, "rnn2", &kind);
  EXPECT_EQ(kind, ErrorKind::kShape);
  EXPECT_NE(message.find("rnn2.rnn.weight_hh_l1 is [64,17], expected [64,16]"), std::string::npos) << message;
}

TEST(RecurrentNetLoad, WrongRankAndWrongValueCountAndNonFinite) {
  io::TensorMap tensors = small_net("n");
  tensors["n.linear2.bias"] = io::Tensor{{5, 1}, std::vector<float>(5, 0.0f)};
  tensors["n.linear1.bias"].values.pop_back();
  tensors["n.rnn.weight_ih_l0"].values[100] = std::nanf("");
  const std::string message = load_error(tensors, "n");
  EXPECT_NE(message.find("n.linear2.bias is [5,1], expected [5]"), std::string::npos) << message;
  EXPECT_NE(message.find("n.linear1.bias holds 15 values, expected 16"), std::string::npos) << message;
  EXPECT_NE(message.find("n.rnn.weight_ih_l0 has a non-finite value at flat index 100"), std::string::npos) << message;
  EXPECT_NE(message.find("3 problems"), std::string::npos) << message;
}

TEST(RecurrentNetLoad, InitNetOutputMustBeTwiceLayersTimesHidden) {
  io::TensorMap tensors = small_net("rnn2");
  tensors["rnn2.init_net.4.weight"] = io::Tensor{{60, 12}, std::vector<float>(60 * 12, 0.1f)};
  tensors["rnn2.init_net.4.bias"] = io::Tensor{{60}, std::vector<float>(60, 0.1f)};
  const std::string message = load_error(tensors, "rnn2");
  EXPECT_NE(message.find("rnn2.init_net.4.weight is [60,12], expected [64,12]"), std::string::npos) << message;
  EXPECT_NE(message.find("rnn2.init_net.4.bias is [60], expected [64]"), std::string::npos) << message;
}

TEST(RecurrentNetLoad, OneErrorListsMissingExtraAndMisshapedTogether) {
  io::TensorMap tensors = small_net("rnn4");
  tensors.erase("rnn4.linear2.bias");
  tensors.erase("rnn4.init_net.2.weight");
  tensors["rnn4.rnn.weight_ih_l2x"] = io::Tensor{{3}, {1, 2, 3}};
  tensors["rnn4.init_net.1.weight"] = io::Tensor{{1}, {1}};  // ReLU has no parameters
  tensors["rnn4.rnn.bias_ih_l0"] = io::Tensor{{63}, std::vector<float>(63, 0.0f)};
  tensors["rnn5.linear1.weight"] = io::Tensor{{1}, {1}};  // another net's: not ours to judge
  const std::string message = load_error(tensors, "rnn4");
  for (const char* part : {"rnn4: 5 problems with the tensors", "missing rnn4.linear2.bias (expected [5])",
                           "missing rnn4.init_net.2.weight (expected [-1,8])",
                           "unexpected tensor rnn4.rnn.weight_ih_l2x [3]", "unexpected tensor rnn4.init_net.1.weight [1]",
                           "rnn4.rnn.bias_ih_l0 is [63], expected [64]"}) {
    EXPECT_NE(message.find(part), std::string::npos) << part << "\n in: " << message;
  }
  EXPECT_EQ(message.find("rnn5"), std::string::npos) << message;
}

TEST(RecurrentNetLoad, MissingLayerOneTensorsAreListed) {
  io::TensorMap tensors = small_net("r");
  tensors.erase("r.rnn.weight_ih_l1");
  tensors.erase("r.rnn.weight_hh_l1");
  const std::string message = load_error(tensors, "r");
  EXPECT_NE(message.find("missing r.rnn.weight_ih_l1 (expected [64,16])"), std::string::npos) << message;
  EXPECT_NE(message.find("missing r.rnn.weight_hh_l1 (expected [64,16])"), std::string::npos) << message;
}

TEST(RecurrentNetLoad, NothingUnderThePrefixListsEveryTensor) {
  const std::string message = load_error(small_net("rnn2"), "rnn7");
  EXPECT_NE(message.find("rnn7: 12 problems"), std::string::npos) << message;
  EXPECT_NE(message.find("missing rnn7.linear1.weight (expected [-1,-1])"), std::string::npos) << message;
  EXPECT_NE(message.find("missing rnn7.rnn.bias_hh_l1"), std::string::npos) << message;
}

}  // namespace
}  // namespace robustcap::nn
