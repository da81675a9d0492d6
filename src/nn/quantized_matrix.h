#pragma once
// bf16 and int8 copies of a PackedMatrix, made once at load (RecurrentNet::with_precision).
//
// PackedBf16Matrix keeps the blocking of packed_matrix.h (blocks of kBlockRows rows, chunks of
// kLanes columns, rows interleaved) with 2-byte elements, two chunks paired in one 64-byte line:
//   block b, chunk pair m, row r, word j (32 bits)  ->  words[((b * pairs + m) * kBlockRows + r) * kLanes + j]
//   low 16 bits: column 32m + j; high 16 bits: column 32m + 16 + j
// so one load gives a row's 16 lanes of two chunks, widened to fp32 (exact) by one shift (low
// halves) and one and (high halves), without cross-lane conversions; the kernel then does the
// fp32 kernel's arithmetic in its order (lane j: columns j, j + 16, ...), giving its bits.
//
// PackedInt8Matrix uses the same blocking with chunks of kInt8Lanes = 64 columns (one cache line,
// one zmm of bytes, 16 vpdpbusd lanes of 4 bytes):
//   block b, chunk k, row r, byte j  ->  data[((b * chunks + k) * kBlockRows + r) * kInt8Lanes + j]
// Its columns come in up to kMaxInt8Groups groups (linear layers: one; a fused LSTM layer: W_ih's
// and W_hh's columns), each starting on a chunk boundary and quantised on its own: per row and
// group, s_w = max|w| / 127 and q = round(w / s_w) in [-127, 127]. Rows past `rows` and columns
// past each group are zero.
#include <array>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <span>

#include "nn/packed_matrix.h"

namespace robustcap::nn::detail {

// fp32 -> bf16, round to nearest even (finite inputs; the weights are checked finite at load).
std::uint16_t float_to_bf16(float value) noexcept;
float bf16_to_float(std::uint16_t value) noexcept;

// Frees std::aligned_alloc'd storage.
struct AlignedFree {
  void operator()(void* p) const noexcept { std::free(p); }
};

class PackedBf16Matrix {
 public:
  PackedBf16Matrix() = default;
  // Every element of `w` rounded to bf16, in w's layout.
  explicit PackedBf16Matrix(const PackedMatrix& w);

  int rows() const noexcept { return rows_; }
  int padded_rows() const noexcept { return round_up(rows_, kBlockRows); }
  int padded_cols() const noexcept { return padded_cols_; }
  int row_blocks() const noexcept { return padded_rows() / kBlockRows; }
  int chunks() const noexcept { return padded_cols_ / kLanes; }
  int chunk_pairs() const noexcept { return (chunks() + 1) / 2; }
  const std::uint32_t* data() const noexcept { return data_.get(); }
  // 32-bit words: an odd last chunk's high halves are zero padding.
  std::size_t size() const noexcept { return static_cast<std::size_t>(padded_rows()) * chunk_pairs() * kLanes; }
  std::int64_t bytes() const noexcept { return static_cast<std::int64_t>(size() * sizeof(std::uint32_t)); }
  // The weight as the kernels see it (widened to fp32).
  float at(int row, int col) const noexcept;

 private:
  int rows_ = 0;
  int padded_cols_ = 0;
  std::unique_ptr<std::uint32_t[], AlignedFree> data_;
};

inline constexpr int kInt8Lanes = 64;     // int8 columns per chunk
inline constexpr int kMaxInt8Groups = 2;  // column groups quantised separately ([W_ih | W_hh])

// One column group: where its inputs are in the fp32 input vector, how many, and where its int8
// columns start.
struct Int8Group {
  int column = 0;    // first column in the fp32 input vector (and in the PackedMatrix)
  int cols = 0;      // real columns
  int q_column = 0;  // first int8 column (a multiple of kInt8Lanes)
  int chunks() const noexcept { return round_up(cols, kInt8Lanes) / kInt8Lanes; }
};

class PackedInt8Matrix {
 public:
  PackedInt8Matrix() = default;
  // Quantises `w`, whose columns [g.column, g.column + g.cols) form group g (at most
  // kMaxInt8Groups groups, in increasing column order; q_column is filled in here).
  PackedInt8Matrix(const PackedMatrix& w, std::span<const Int8Group> groups);

  int rows() const noexcept { return rows_; }
  int padded_rows() const noexcept { return round_up(rows_, kBlockRows); }
  int padded_cols() const noexcept { return padded_cols_; }
  int row_blocks() const noexcept { return padded_rows() / kBlockRows; }
  int chunks() const noexcept { return padded_cols_ / kInt8Lanes; }
  int group_count() const noexcept { return group_count_; }
  const Int8Group& group(int g) const noexcept { return groups_[g]; }
  const std::int8_t* data() const noexcept { return data_.get(); }
  // Per group, padded_rows() values: the row scales s_w, and 128 * (sum of the row's q) (what the
  // u8 x s8 VNNI products add when x is offset by 128 to be unsigned).
  const float* scales(int g) const noexcept { return scales_.get() + static_cast<std::size_t>(g) * padded_rows(); }
  const std::int32_t* offset_sums(int g) const noexcept {
    return offset_sums_.get() + static_cast<std::size_t>(g) * padded_rows();
  }
  std::size_t size() const noexcept { return static_cast<std::size_t>(padded_rows()) * padded_cols_; }
  // Weights, scales and offset sums: what a step's product reads.
  std::int64_t bytes() const noexcept {
    return static_cast<std::int64_t>(size() + static_cast<std::size_t>(group_count_) * padded_rows() * 8);
  }
  std::int8_t q(int row, int q_col) const noexcept;
  // Bytes of the per-product scratch matvec() needs: the quantised input (padded_cols(), rounded
  // to 64) and the int32 dot products of every row and group.
  std::size_t scratch_bytes() const noexcept {
    return static_cast<std::size_t>(round_up(padded_cols_, 64)) +
           static_cast<std::size_t>(group_count_) * padded_rows() * sizeof(std::int32_t);
  }

 private:
  int rows_ = 0;
  int padded_cols_ = 0;
  int group_count_ = 0;
  std::array<Int8Group, kMaxInt8Groups> groups_{};
  std::unique_ptr<std::int8_t[], AlignedFree> data_;
  std::unique_ptr<float[], AlignedFree> scales_;
  std::unique_ptr<std::int32_t[], AlignedFree> offset_sums_;
};

}  // namespace robustcap::nn::detail
