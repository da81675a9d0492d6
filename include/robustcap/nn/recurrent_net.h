#pragma once
// The method's recurrent block (spec §3.1): linear1 -> ReLU -> 2-layer LSTM -> linear2, with
// RNN-P1's optional init_net (spec §3.2). PyTorch semantics: gate order i, f, g, o; both biases.
//
// RecurrentNet is immutable and shared by every stream; RecurrentState holds one stream's (h, c)
// and scratch, sized at construction. step() never allocates.
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/io/tensor.h"

namespace robustcap::nn {

class RecurrentNet {
 public:
  // Builds from state-dict tensors "<prefix>.linear1.weight", "<prefix>.rnn.weight_ih_l0", ...
  // Widths come from the tensor shapes. Throws robustcap::Error listing every missing, extra or
  // misshaped tensor of this net.
  static RecurrentNet from_tensors(const io::TensorMap& tensors, std::string_view prefix);

  int input_size() const noexcept;
  int hidden_size() const noexcept;
  int output_size() const noexcept;
  int num_layers() const noexcept;
  bool has_init_net() const noexcept;
  std::int64_t parameter_count() const noexcept;
  // Weight bytes streamed by one step (everything step() reads once).
  std::int64_t step_bytes() const noexcept;

  // Implementation detail, public for the kernels.
  struct Layer;
  const std::vector<Layer>& layers() const noexcept;
  // (full definition in src/nn)
 private:
  struct Impl;
  std::shared_ptr<const Impl> impl_;
  friend class RecurrentState;
  friend void step(const RecurrentNet&, class RecurrentState&, std::span<const float>, std::span<float>);
};

class RecurrentState {
 public:
  explicit RecurrentState(const RecurrentNet& net);
  // Zero (h, c): the state of a fresh sequence.
  void reset() noexcept;
  // h and c of one layer (hidden_size floats each).
  std::span<const float> h(int layer) const noexcept;
  std::span<const float> c(int layer) const noexcept;
  std::span<float> h(int layer) noexcept;
  std::span<float> c(int layer) noexcept;
};

// One time step: out = linear2(LSTM(ReLU(linear1(in)))) and the state advances.
// in.size() == input_size(), out.size() == output_size().
void step(const RecurrentNet& net, RecurrentState& state, std::span<const float> in, std::span<float> out);
// Spec §3.2 feedback: z = init_net(joints) (69 values); h[l] = z[l*H : (l+1)*H],
// c[l] = z[L*H + l*H : ...]. Requires has_init_net().
void set_state_from_init_net(const RecurrentNet& net, RecurrentState& state, std::span<const float> joints);

}  // namespace robustcap::nn
