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

// The same product for `count` input vectors with one pass over W from memory: each block of
// kBlockRows rows (a few tens of KB) is read from memory once and then from cache for every
// further vector. y_k[r] has the same bits as matvec(w, x_k, bias, y_k).
void matvec_batch(const PackedMatrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept;
void matvec_batch(KernelPath path, const PackedMatrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept;

}  // namespace robustcap::nn::detail
