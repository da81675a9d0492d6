#pragma once
// y = W x + b on a PackedMatrix (fp32), PackedBf16Matrix or PackedInt8Matrix, through the kernel
// path chosen in kernel_path.h.
#include <cstdint>

#include "nn/packed_matrix.h"
#include "nn/quantized_matrix.h"
#include "robustcap/nn/kernel_path.h"

namespace robustcap::nn::detail {

// The path whose fp32 (and bf16) kernels `path` runs: the VNNI paths add int8 kernels only.
constexpr KernelPath float_kernel_path(KernelPath path) noexcept {
  switch (path) {
    case KernelPath::kAvxVnni:
      return KernelPath::kAvx2;
    case KernelPath::kAvx512Vnni:
      return KernelPath::kAvx512;
    default:
      return path;
  }
}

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

// bf16 weights: each weight widened to fp32 (exact), then one fused multiply-add per product
// (acc = fma(w, x, acc), a single rounding) in the fp32 kernel's order (the same 16 lanes, columns
// in order within a lane, the same reduction tree), so every path gives the same bits, within float
// rounding of matvec() on a PackedMatrix holding the bf16-rounded weights (which rounds each
// product before adding it). The AVX2 path needs FMA. (AVX512-BF16's vdpbf16ps is not used: it
// rounds x to bf16 too and pairs products before adding, which would make that path differ from the
// others.)
void matvec(const PackedBf16Matrix& w, const float* x, const float* bias, float* y) noexcept;
void matvec(KernelPath path, const PackedBf16Matrix& w, const float* x, const float* bias, float* y) noexcept;
void matvec_batch(const PackedBf16Matrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept;
void matvec_batch(KernelPath path, const PackedBf16Matrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept;

// int8 weights. Each column group g of x (w.group(g): x[column, column + cols)) is quantised into
// xq: s_x = max|x| / 127, q = round_half_even(x * (127 / max|x|)) (a zero group: s_x = 0, q = 0); then
//   y[r] = float(dot_0) * (s_w[r,0] * s_x[0]) + float(dot_1) * (s_w[r,1] * s_x[1]) + bias[r]
// with dot_g the exact int32 dot product of the group's int8 weights and inputs, in that order, so
// every path gives the same bits. x must hold finite floats; xq is scratch of w.scratch_bytes()
// bytes, 4-byte aligned. Allocation-free, no throw.
void matvec(const PackedInt8Matrix& w, const float* x, const float* bias, std::int8_t* xq, float* y) noexcept;
void matvec(KernelPath path, const PackedInt8Matrix& w, const float* x, const float* bias, std::int8_t* xq,
            float* y) noexcept;
// One pass over W for `count` vectors, each with its own scratch xqs[k]; y_k has the bits of matvec().
void matvec_batch(const PackedInt8Matrix& w, const float* const* xs, int count, const float* bias,
                  std::int8_t* const* xqs, float* const* ys) noexcept;
void matvec_batch(KernelPath path, const PackedInt8Matrix& w, const float* const* xs, int count, const float* bias,
                  std::int8_t* const* xqs, float* const* ys) noexcept;

// The quantisation above of n floats into q[0, padded_n) (zeros past n); returns s_x.
float quantise_symmetric(const float* x, int n, std::int8_t* q, int padded_n) noexcept;

}  // namespace robustcap::nn::detail
