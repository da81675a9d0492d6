#pragma once
// The loaded form of a RecurrentNet and the layout of its per-stream buffer.
#include <cstddef>
#include <cstdint>
#include <vector>

#include "nn/packed_matrix.h"
#include "nn/quantized_matrix.h"
#include "robustcap/nn/precision.h"
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::nn {

namespace detail {

// y = W x + b; `in` and `out` are the unpadded widths. The weights of the net's precision are
// filled, the others empty (init_net layers are always fp32).
struct LinearLayer {
  // The weights this layer's products use. An int8 net keeps linear1 and linear2 in bf16: their
  // inputs (raw sensor features of mixed scales) and outputs (positions in metres, 6D rotations)
  // lose most under int8, and they are ~1-4% of the net's bytes.
  Precision precision = Precision::kFp32;
  PackedMatrix weight;
  PackedBf16Matrix weight_bf16;
  PackedInt8Matrix weight_int8;  // one column group: [0, in)
  std::vector<float> bias;
  int in = 0;
  int out = 0;
};

// One LSTM layer: z = [W_ih | W_hh] [x ; h] + (b_ih + b_hh). The input vector is the layer's
// slot in the state buffer: x at columns [0, in), h at [h_column, h_column + H), zeros between.
struct LstmLayer {
  PackedMatrix fused;             // fp32 nets
  PackedBf16Matrix fused_bf16;    // bf16 nets
  PackedInt8Matrix fused_int8;    // int8 nets: column groups x = [0, in) and h = [h_column, h_column + H)
  std::vector<float> bias;
  int in = 0;
  int h_column = 0;  // round_up(in, kLanes)
};

// Offsets (floats) into RecurrentState's buffer. Every region starts on a kLanes boundary and its
// padding stays zero, so each region can be a kernel input read to its padded width.
struct StateLayout {
  std::size_t input = 0;          // the step input, copied in (round_up(input_size, kLanes))
  std::vector<std::size_t> xh;    // per layer: [x | h]; h of layer l lives here
  std::vector<std::size_t> c;     // per layer: c
  std::size_t gates = 0;          // z of the current layer (4H)
  std::size_t init_input = 0;     // init_net input (joints)
  std::vector<std::size_t> init;  // init_net layer outputs
  std::size_t quantised = 0;      // int8 nets: a product's input as int8 (the widest int8 matrix's columns)
  std::size_t total = 0;
};

}  // namespace detail

struct RecurrentNet::Impl {
  Precision precision = Precision::kFp32;  // of linear1, the LSTM layers and linear2
  int input_size = 0;
  int hidden_size = 0;
  int output_size = 0;
  detail::LinearLayer linear1;
  std::vector<detail::LstmLayer> lstm;
  detail::LinearLayer linear2;
  std::vector<detail::LinearLayer> init_net;  // empty: no init_net
  std::int64_t parameter_count = 0;
  std::int64_t step_bytes = 0;
  detail::StateLayout layout;
};

}  // namespace robustcap::nn
