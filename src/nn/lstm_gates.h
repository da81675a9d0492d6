#pragma once
// The LSTM cell update after the gate pre-activations z = W [x; h] + b are known (spec §3.1):
// i = σ(z_i), f = σ(z_f), g = tanh(z_g), o = σ(z_o); c' = f c + i g; h' = o tanh(c').

#include "robustcap/nn/kernel_path.h"

namespace robustcap::nn::detail {

// z holds 4h floats in PyTorch's order i, f, g, o. Updates c (h floats) in place and writes h'
// to h_out (h floats). Vectorised on the kernel path of kernel_path.h (AVX-512, AVX2, or plain
// C++ that the compiler vectorises for the baseline ISA), with the same bits on every path: no
// fused multiply-add, same operation order.
void lstm_gates(const float* z, int h, float* c, float* h_out) noexcept;
void lstm_gates(KernelPath path, const float* z, int h, float* c, float* h_out) noexcept;

}  // namespace robustcap::nn::detail
