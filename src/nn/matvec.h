#pragma once
// y = W x + b on a PackedMatrix, through the kernel path chosen in kernel_path.h.
#include "nn/packed_matrix.h"
#include "robustcap/nn/kernel_path.h"

namespace robustcap::nn::detail {

// Writes y[r] = sum_c W[r,c] x[c] + bias[r] for r < w.rows(). x must hold w.padded_cols() finite
// floats (zeros in the padding columns); y and bias hold w.rows(). Allocation-free, no throw.
// The sum of a row runs over 16 lanes (lane j takes columns j, j+16, ...), each product rounded
// and then added, and the lanes are reduced by the tree (j + 8, + 4, + 2, + 1); every path keeps
// that order, so all paths give the same bits.
void matvec(const PackedMatrix& w, const float* x, const float* bias, float* y) noexcept;
// The same with an explicit path (tests); `path` must be supported.
void matvec(KernelPath path, const PackedMatrix& w, const float* x, const float* bias, float* y) noexcept;

}  // namespace robustcap::nn::detail
