#pragma once
// The method's recurrent block (spec §3.1): linear1 -> ReLU -> 2-layer LSTM -> linear2, with
// RNN-P1's optional init_net (spec §3.2). PyTorch semantics: gate order i, f, g, o; both biases.
//
// RecurrentNet is immutable and shared by every stream (copies share one set of weights);
// RecurrentState holds one stream's (h, c) and all scratch, sized at construction. step() and
// set_state_from_init_net() never allocate and never throw.
//
// The weights are repacked at load into the streaming layout of src/nn/packed_matrix.h, with
// [W_ih | W_hh] fused per layer and b_ih + b_hh summed once, so one LSTM layer is one pass over
// 4H x (in + H) floats. The kernel path (AVX-512, AVX2, portable, and the VNNI paths for int8) is
// chosen at run time; all paths give the same bits for a given weight precision (see
// kernel_path.h). The weights load in fp32; with_precision() makes a bf16 or int8 copy.
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/io/tensor.h"
#include "robustcap/io/tensor_view.h"
#include "robustcap/nn/precision.h"

namespace robustcap::nn {

class RecurrentState;

class RecurrentNet {
 public:
  // Builds from state-dict tensors "<prefix>.linear1.weight", "<prefix>.rnn.weight_ih_l0", ...
  // (an empty prefix means the bare names "linear1.weight", ... of a per-network file). Widths and
  // the number of LSTM layers come from the tensor shapes and names; "<prefix>.init_net.{0,2,4}.*"
  // is optional (Linear layers at the even indices, ReLU between, last one 2*layers*H wide).
  // Throws robustcap::Error listing, in one message, every missing, extra (under the prefix),
  // misshaped or non-finite tensor of this net.
  static RecurrentNet from_tensors(const io::TensorMap& tensors, std::string_view prefix);
  // The same from views (io::map_safetensors, io::map_torch_state_dict): each weight is packed in
  // one pass from where it lies, and its bytes are released (TensorView::release) once packed.
  static RecurrentNet from_tensors(const io::TensorViewMap& tensors, std::string_view prefix);

  // This net with the step weights (linear1, the fused LSTM layers, linear2) in `precision`,
  // converted here, once (init_net stays fp32: it runs once per sequence). The result shares no
  // mutable data with this net; its states are its own (RecurrentState(result)). kBf16: each
  // weight rounded to bf16 (nearest even), products in fp32. kInt8: the LSTM layers in symmetric
  // per-row int8 (W_ih and W_hh parts of a row scaled separately), each step's inputs quantised
  // per vector, exact integer dot products (matvec.h has the formula); linear1 and linear2 in bf16
  // (precision.h says why). with_precision(precision())
  // returns this net. Throws robustcap::Error(kUnsupported) when converting a bf16 or int8 net to
  // another precision (convert the fp32 net instead: re-quantising loses accuracy twice).
  RecurrentNet with_precision(Precision precision) const;
  Precision precision() const noexcept;

  int input_size() const noexcept;
  int hidden_size() const noexcept;
  int output_size() const noexcept;
  int num_layers() const noexcept;
  bool has_init_net() const noexcept;
  // Input width of init_net (69 joints coordinates for rnn2); 0 without init_net.
  int init_input_size() const noexcept;
  // Parameters as stored in the state dict (both LSTM biases counted), init_net included.
  std::int64_t parameter_count() const noexcept;
  // Weight bytes streamed by one step (everything step() reads once), packed layout with its
  // padding, in this net's precision (int8: the row scales and the VNNI kernels' offset sums
  // included); biases included, init_net excluded (step() does not read it).
  std::int64_t step_bytes() const noexcept;

  // Implementation detail (src/nn/recurrent_net_impl.h), for the kernels and white-box tests.
  struct Impl;
  const Impl& impl() const noexcept { return *impl_; }

 private:
  explicit RecurrentNet(std::shared_ptr<const Impl> impl) : impl_(std::move(impl)) {}
  std::shared_ptr<const Impl> impl_;
  friend class RecurrentState;
};

class RecurrentState {
 public:
  // Zero state for `net`; keeps the net's weights alive (shared). Allocates all scratch here.
  explicit RecurrentState(const RecurrentNet& net);
  // Zero (h, c): the state of a fresh sequence.
  void reset() noexcept;
  // h and c of one layer (hidden_size floats each), 0 <= layer < num_layers. Writable, for
  // snapshots and external initialisation.
  std::span<const float> h(int layer) const noexcept;
  std::span<const float> c(int layer) const noexcept;
  std::span<float> h(int layer) noexcept;
  std::span<float> c(int layer) noexcept;

  // The net this state belongs to (step() requires the same one).
  const RecurrentNet::Impl& net() const noexcept { return *net_; }
  // Scratch and state, laid out by the net (src/nn/recurrent_net_impl.h).
  float* buffer() noexcept { return buffer_.data(); }
  const float* buffer() const noexcept { return buffer_.data(); }

 private:
  std::shared_ptr<const RecurrentNet::Impl> net_;
  std::vector<float> buffer_;
};

// One time step: out = linear2(LSTM(ReLU(linear1(in)))) and the state advances (in the net's
// precision; in int8 the inputs of each product are quantised here, into the state's scratch).
// Preconditions (checked; a violation is a programming error and aborts with a message):
// in.size() == input_size(), out.size() == output_size(), state made for this net.
void step(const RecurrentNet& net, RecurrentState& state, std::span<const float> in, std::span<float> out);
// Offline throughput: one step of B = states.size() independent streams, each weight block read
// from memory once for up to kMaxStepBatch streams (larger B runs in passes of that many). Gives
// the same bits as B calls of step(). in is [B, input_size] and out [B, output_size], row-major.
// Preconditions (checked, abort): sizes as stated, every state made for this net, no state twice.
inline constexpr int kMaxStepBatch = 32;
void step_batch(const RecurrentNet& net, std::span<RecurrentState* const> states, std::span<const float> in,
                std::span<float> out);
// Spec §3.2 feedback: z = init_net(joints) (69 values); h[l] = z[l*H : (l+1)*H],
// c[l] = z[L*H + l*H : ...]. Preconditions (checked, abort): has_init_net(),
// joints.size() == init_input_size(), state made for this net.
void set_state_from_init_net(const RecurrentNet& net, RecurrentState& state, std::span<const float> joints);

}  // namespace robustcap::nn
