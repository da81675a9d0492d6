#pragma once
// The shape of one recurrent block, the six nets of the method at the paper's widths (spec §3.3),
// and random state-dict tensors of a given shape, for tests and benchmarks that need a net of
// realistic size without the authors' checkpoint.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "robustcap/io/tensor.h"

namespace robustcap::nn {

struct BlockShape {
  int input_size = 0;   // linear1 input width
  int hidden_size = 0;  // H: linear1 output, LSTM input and hidden width
  int output_size = 0;  // linear2 output width
  int num_layers = 2;   // LSTM layers
  // init_net widths before the last layer: {input, hidden1, hidden2, ...}; the last layer is
  // 2 * num_layers * H wide. Empty: no init_net.
  std::vector<int> init_net_widths;
};

struct NamedBlockShape {
  std::string name;  // state-dict prefix, "rnn2" ...
  BlockShape shape;
};

// rnn2 (with init_net 69 -> 512 -> 1024 -> 2048), rnn3, rnn4, rnn6, rnn7, rnn8 (spec §3.3 / §3.5).
std::vector<NamedBlockShape> paper_block_shapes();

// Parameters of a block of this shape, counted as the state dict stores them.
std::int64_t parameter_count(const BlockShape& shape) noexcept;

// Tensors "<prefix>.linear1.weight", ... with PyTorch's default initialisation ranges
// (uniform in +-1/sqrt(fan_in); LSTM +-1/sqrt(H)), deterministic in `seed`.
io::TensorMap random_block_tensors(const BlockShape& shape, std::string_view prefix, std::uint64_t seed);

}  // namespace robustcap::nn
