#pragma once
// The six networks of the method (spec §3.3-3.5), loaded once and shared read-only by every
// Estimator (many streams may use one MethodWeights).
//
// Tensor names are the authors' state-dict names ("rnn2.linear1.weight", ...). Widths are read from
// the shapes (H = rnnK.rnn.weight_hh_l0 columns), never assumed, so the paper's checkpoint and
// reduced-width test weights load alike; the input and output sizes are fixed by the method.
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <string_view>

#include "robustcap/io/tensor.h"
#include "robustcap/io/tensor_view.h"
#include "robustcap/nn/precision.h"
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::fusion {

// The networks in the order the hidden-state list of the original keeps them.
enum class Net : std::uint8_t { kRnn2, kRnn3, kRnn4, kRnn6, kRnn7, kRnn8 };
inline constexpr int kNumNets = 6;
constexpr int index(Net n) noexcept { return static_cast<int>(n); }
// "rnn2", "rnn3", ... (the state-dict prefixes).
std::string_view net_name(Net n) noexcept;
// Input and output sizes of each network (spec §3.3-3.4).
int net_input_size(Net n) noexcept;
int net_output_size(Net n) noexcept;

// Safetensors metadata keys that record the method's scalars the weights were trained for (spec
// §4.4, base/method_rates.h): the frame rate and rnn3's velocity scale, as decimal text ("60", "3").
inline constexpr std::string_view kFpsMetadataKey = "robustcap.fps";
inline constexpr std::string_view kVelocityScaleMetadataKey = "robustcap.velocity_scale";
// The precision a file's step weights were saved in ("bf16": `import-weights --precision bf16`
// stored them as BF16); absent means fp32. MethodWeights::stored_precision reports it.
inline constexpr std::string_view kPrecisionMetadataKey = "robustcap.precision";
// The two entries above with the runtime's values, for every writer of method weights (the
// trainer's export, import-weights).
std::map<std::string, std::string> method_metadata();
// Checks the entries above where present (files without them, older exports, load as before) and
// throws robustcap::Error(kValue) naming `source`, the key, the value found and the runtime's one
// when one disagrees or is not a number.
void check_method_metadata(const std::map<std::string, std::string>& metadata, std::string_view source);

class MethodWeights {
 public:
  // Checks every tensor against spec §3.5 (names; shapes with each net's width taken from its
  // rnn.weight_hh_l0) and throws robustcap::Error(kShape or kMissing) listing EVERY missing,
  // extra or misshaped tensor in one message, prefixed by `source` (the file name).
  static MethodWeights from_tensors(const io::TensorMap& tensors, std::string_view source = "weights");
  // The same from views of the tensors where they lie (io::map_safetensors, io::map_torch_state_dict):
  // each network packs its weights straight from the views, the six networks on as many threads as
  // the machine has cores (at most six), and each tensor's bytes are released once packed, so a
  // load holds about one copy of the weights.
  static MethodWeights from_tensors(const io::TensorViewMap& tensors, std::string_view source = "weights");
  // Reads the authors' .pt state dict (taken as the paper's 60 fps and velocity scale 3) or a
  // .safetensors file, chosen by the extension; a .safetensors whose metadata records another frame
  // rate or velocity scale than the runtime's is refused (check_method_metadata). The file is
  // mapped and packed in place (from_tensors of views): one copy of the weights, no more.
  static MethodWeights load(const std::filesystem::path& path);
  // Spec §3.5 problems of `tensors` as one line each; empty when the set is valid.
  static std::string check(const io::TensorMap& tensors);

  // The same networks with every step matrix at `precision` (nn::RecurrentNet::with_precision;
  // quantised here, once, never per frame). kFp32 on fp32 weights gives identical networks.
  MethodWeights with_precision(nn::Precision precision) const;
  nn::Precision precision() const noexcept;
  // The precision the loaded file stored the step weights in (kPrecisionMetadataKey; fp32 for the
  // authors' .pt and files without the key): the precision to run them at unless asked otherwise.
  nn::Precision stored_precision() const noexcept;

  const nn::RecurrentNet& net(Net n) const noexcept;
  int width(Net n) const noexcept { return net(n).hidden_size(); }
  std::int64_t parameter_count() const noexcept;
  // Weight bytes one estimator step reads when every network is stepped once (the lower bound on
  // the memory traffic of a step).
  std::int64_t step_bytes() const noexcept;
  const std::string& source() const noexcept;

 private:
  struct Impl;
  std::shared_ptr<const Impl> impl_;
};

}  // namespace robustcap::fusion
