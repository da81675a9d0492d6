#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <map>
#include <random>
#include <string>

#include "fusion/reference_support.h"
#include "robustcap/base/error.h"
#include "robustcap/base/method_rates.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/safetensors.h"
#include "robustcap/io/torch_checkpoint.h"

namespace robustcap::fusion {
namespace {

io::TensorMap reference_tensors() {
  return io::read_torch_state_dict(testing::reference_dir() / "weights.pt");
}

TEST(MethodWeights, LoadsReferenceWidthsFromShapes) {
  const MethodWeights w = MethodWeights::load(testing::reference_dir() / "weights.pt");
  for (int i = 0; i < kNumNets; ++i) {
    const Net n = static_cast<Net>(i);
    EXPECT_EQ(w.width(n), 64) << net_name(n);
    EXPECT_EQ(w.net(n).input_size(), net_input_size(n));
    EXPECT_EQ(w.net(n).output_size(), net_output_size(n));
  }
  EXPECT_TRUE(w.net(Net::kRnn2).has_init_net());
  EXPECT_FALSE(w.net(Net::kRnn3).has_init_net());
  std::int64_t expected = 0;
  for (const auto& [name, t] : reference_tensors()) expected += t.numel();
  EXPECT_EQ(w.parameter_count(), expected);
}

TEST(MethodWeights, ListsEveryProblemInOneError) {
  io::TensorMap t = reference_tensors();
  t.erase("rnn3.linear2.bias");                          // missing
  t.erase("rnn2.init_net.4.weight");                     // missing (feedback FCN)
  t["rnn7.linear1.weight"].shape = {64, 140};            // misshaped input size
  t["rnn7.linear1.weight"].values.resize(64 * 140);
  t["rnn5.linear1.weight"] = io::Tensor{{4, 4}, std::vector<float>(16)};  // extra
  try {
    (void)MethodWeights::from_tensors(t, "bad.pt");
    FAIL() << "accepted";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_EQ(e.kind(), ErrorKind::kShape);
    EXPECT_NE(m.find("bad.pt"), std::string::npos) << m;
    EXPECT_NE(m.find("missing rnn3.linear2.bias"), std::string::npos) << m;
    EXPECT_NE(m.find("missing rnn2.init_net.4.weight"), std::string::npos) << m;
    EXPECT_NE(m.find("rnn7.linear1.weight is [64,140], expected [64,141]"), std::string::npos) << m;
    EXPECT_NE(m.find("unexpected tensor rnn5.linear1.weight"), std::string::npos) << m;
  }
}

TEST(MethodWeights, InconsistentWidthIsReported) {
  // rnn4 at width 32 in one LSTM matrix while its hh matrix says 64.
  io::TensorMap t = reference_tensors();
  t["rnn4.rnn.weight_ih_l1"] = io::Tensor{{128, 32}, std::vector<float>(128 * 32)};
  EXPECT_NE(MethodWeights::check(t).find("rnn4.rnn.weight_ih_l1 is [128,32], expected [256,64]"), std::string::npos)
      << MethodWeights::check(t);
  EXPECT_EQ(MethodWeights::check(reference_tensors()), "");
}

TEST(MethodWeights, EmptyMapListsAllNets) {
  const std::string m = MethodWeights::check({});
  for (const char* n : {"rnn2", "rnn3", "rnn4", "rnn6", "rnn7", "rnn8"})
    EXPECT_NE(m.find(std::string(n) + ": width unknown"), std::string::npos) << m;
  EXPECT_NE(m.find("missing rnn8.linear2.bias"), std::string::npos);
}

TEST(MethodWeights, RejectsUnknownExtension) {
  try {
    (void)MethodWeights::load("weights.bin");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kUnsupported);
    EXPECT_NE(std::string(e.what()).find("weights.bin"), std::string::npos);
  }
}

// The reference weights as a .safetensors with `metadata`, in a file removed at scope exit.
class MetadataFile {
 public:
  explicit MetadataFile(const std::map<std::string, std::string>& metadata)
      : path_(std::filesystem::temp_directory_path() /
              ("robustcap_method_metadata_" + std::to_string(::getpid()) + ".safetensors")) {
    io::write_safetensors(path_, reference_tensors(), metadata);
  }
  ~MetadataFile() { std::filesystem::remove(path_); }
  MetadataFile(const MetadataFile&) = delete;
  MetadataFile& operator=(const MetadataFile&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// The error `MethodWeights::load` throws for `metadata`; fails the test when it loads.
std::string load_error(const std::map<std::string, std::string>& metadata) {
  const MetadataFile file(metadata);
  try {
    (void)MethodWeights::load(file.path());
  } catch (const Error& e) {
    EXPECT_EQ(e.kind(), ErrorKind::kValue) << e.what();
    const std::string m = e.what();
    EXPECT_NE(m.find(file.path().string()), std::string::npos) << m;
    return m;
  }
  ADD_FAILURE() << "accepted metadata";
  return {};
}

TEST(MethodWeights, MethodMetadataHoldsTheRuntimeValues) {
  const auto m = method_metadata();
  EXPECT_EQ(m.at(std::string(kFpsMetadataKey)), "60");
  EXPECT_EQ(m.at(std::string(kVelocityScaleMetadataKey)), "3");
  EXPECT_EQ(std::stod(m.at("robustcap.fps")), method::kNetworkFps);
  EXPECT_EQ(std::stod(m.at("robustcap.velocity_scale")), method::kVelocityScale);
  // What the writers store loads, and so does a file without the keys (older exports).
  {
    const MetadataFile file(m);
    EXPECT_EQ(MethodWeights::load(file.path()).width(Net::kRnn2), 64);
  }
  const MetadataFile old(std::map<std::string, std::string>{{"source", "weights.pt"}});
  EXPECT_EQ(MethodWeights::load(old.path()).width(Net::kRnn2), 64);
  // The same values in another spelling agree.
  EXPECT_NO_THROW(check_method_metadata({{"robustcap.fps", "60.0"}, {"robustcap.velocity_scale", "3.0"}}, "w"));
}

TEST(MethodWeights, RefusesAFileTrainedForAnotherFrameRate) {
  auto metadata = method_metadata();
  metadata["robustcap.fps"] = "30";
  const std::string m = load_error(metadata);
  EXPECT_NE(m.find("metadata robustcap.fps is '30', expected 60"), std::string::npos) << m;
  EXPECT_NE(m.find("frame rate"), std::string::npos) << m;
}

TEST(MethodWeights, RefusesAFileTrainedForAnotherVelocityScale) {
  const std::string m = load_error({{"robustcap.velocity_scale", "1"}});
  EXPECT_NE(m.find("metadata robustcap.velocity_scale is '1', expected 3"), std::string::npos) << m;
  EXPECT_NE(m.find("velocity scale"), std::string::npos) << m;
}

TEST(MethodWeights, RefusesMetadataThatIsNoNumber) {
  for (const char* text : {"sixty", "60fps", "", "nan"}) {
    const std::string m = load_error({{"robustcap.fps", text}});
    EXPECT_NE(m.find("metadata robustcap.fps is '" + std::string(text) + "', expected a number"), std::string::npos)
        << m;
  }
}

}  // namespace
}  // namespace robustcap::fusion
