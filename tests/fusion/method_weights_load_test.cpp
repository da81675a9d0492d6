// MethodWeights::load reads both formats in place (mapped, packed in one pass, nets in parallel):
// the authors' .pt, the same tensors as .safetensors and MethodWeights::from_tensors of the copied
// tensors give the same weights, so every network's step gives the same bits.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "fusion/reference_support.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/safetensors.h"
#include "robustcap/io/torch_checkpoint.h"

namespace robustcap::fusion {
namespace {

// Each net's outputs for a few steps of a fixed input sequence (and its init_net, if any).
std::vector<float> net_outputs(const MethodWeights& w) {
  std::vector<float> all;
  for (int i = 0; i < kNumNets; ++i) {
    const nn::RecurrentNet& net = w.net(static_cast<Net>(i));
    nn::RecurrentState state(net);
    if (net.has_init_net()) {
      std::vector<float> joints(static_cast<std::size_t>(net.init_input_size()));
      for (std::size_t k = 0; k < joints.size(); ++k) joints[k] = 0.02f * static_cast<float>(k % 11) - 0.1f;
      nn::set_state_from_init_net(net, state, joints);
    }
    std::vector<float> in(static_cast<std::size_t>(net.input_size()));
    std::vector<float> out(static_cast<std::size_t>(net.output_size()));
    for (int t = 0; t < 3; ++t) {
      for (std::size_t k = 0; k < in.size(); ++k) in[k] = 0.01f * static_cast<float>((k + t) % 17) - 0.08f;
      nn::step(net, state, in, out);
      all.insert(all.end(), out.begin(), out.end());
    }
  }
  return all;
}

TEST(MethodWeightsLoad, PtSafetensorsAndTensorsGiveTheSameBits) {
  const auto pt = testing::reference_dir() / "weights.pt";
  const io::TensorMap tensors = io::read_torch_state_dict(pt);
  const auto safetensors = std::filesystem::temp_directory_path() /
                           ("robustcap_method_weights_load_" + std::to_string(::getpid()) + ".safetensors");
  io::write_safetensors(safetensors, tensors, method_metadata());
  const std::vector<float> want = net_outputs(MethodWeights::from_tensors(tensors, "tensors"));
  const std::vector<float> from_pt = net_outputs(MethodWeights::load(pt));
  const std::vector<float> from_safetensors = net_outputs(MethodWeights::load(safetensors));
  std::filesystem::remove(safetensors);
  ASSERT_EQ(from_pt.size(), want.size());
  ASSERT_EQ(from_safetensors.size(), want.size());
  EXPECT_EQ(0, std::memcmp(from_pt.data(), want.data(), want.size() * sizeof(float)));
  EXPECT_EQ(0, std::memcmp(from_safetensors.data(), want.data(), want.size() * sizeof(float)));
}

TEST(MethodWeightsLoad, AnErrorOfOneNetSurvivesTheParallelBuild) {
  // Shapes pass the §3.5 check; a NaN is found while rnn6 packs (on whichever thread): the error
  // names the file's source and the tensor.
  io::TensorMap tensors = io::read_torch_state_dict(testing::reference_dir() / "weights.pt");
  tensors["rnn6.rnn.weight_hh_l1"].values[5] = std::nanf("");
  try {
    (void)MethodWeights::from_tensors(tensors, "nan.pt");
    FAIL() << "accepted a NaN";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(e.kind(), ErrorKind::kShape);
    EXPECT_NE(m.find("nan.pt: rnn6: 1 problem with the tensors: rnn6.rnn.weight_hh_l1 has a non-finite value at flat index 5"),
              std::string::npos)
        << m;
  }
}

}  // namespace
}  // namespace robustcap::fusion
