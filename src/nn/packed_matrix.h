#pragma once
// A weight matrix repacked for one sequential, aligned stream through memory.
//
// A step of the recurrent nets is a handful of matrix-vector products whose matrices do not fit
// in the caches, so the cost is the time to read the weights once. The layout makes that read a
// single forward stream the hardware prefetcher follows: rows are grouped in blocks of kBlockRows,
// columns in chunks of kLanes floats (one 64-byte cache line), and a block is stored chunk by
// chunk, its kBlockRows rows interleaved:
//   block b, chunk k, row r, lane j  ->  data[((b * chunks + k) * kBlockRows + r) * kLanes + j]
// Rows past `rows` and columns past each column group are zero, so the kernels never branch on
// edges. Column groups let one matrix hold several source matrices side by side ([W_ih | W_hh]),
// each starting on a chunk boundary so its input can live in its own zero-padded slot.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>

namespace robustcap::nn::detail {

inline constexpr int kLanes = 16;      // floats per chunk: one 64-byte cache line, one AVX-512 register
inline constexpr int kBlockRows = 8;   // rows sharing one pass over the input vector

constexpr int round_up(int n, int multiple) noexcept { return (n + multiple - 1) / multiple * multiple; }

class PackedMatrix {
 public:
  PackedMatrix() = default;
  // A zero matrix of `rows` x `padded_cols`; padded_cols must be a multiple of kLanes.
  PackedMatrix(int rows, int padded_cols);

  PackedMatrix(PackedMatrix&&) noexcept = default;
  PackedMatrix& operator=(PackedMatrix&&) noexcept = default;
  PackedMatrix(const PackedMatrix& other);
  PackedMatrix& operator=(const PackedMatrix& other);

  // Copies a row-major [rows, src_cols] matrix into columns [col_offset, col_offset + src_cols),
  // in one pass in storage order. Returns false when a value copied is not finite (it is copied).
  bool set_columns(const float* row_major, int src_cols, int col_offset);
  // The same from float32 bytes in the host's order at any alignment (a mapped weight file).
  bool set_columns_from_bytes(const void* row_major_f32, int src_cols, int col_offset);

  int rows() const noexcept { return rows_; }
  int padded_rows() const noexcept { return round_up(rows_, kBlockRows); }
  int padded_cols() const noexcept { return padded_cols_; }
  int row_blocks() const noexcept { return padded_rows() / kBlockRows; }
  int chunks() const noexcept { return padded_cols_ / kLanes; }
  const float* data() const noexcept { return data_.get(); }
  std::size_t size() const noexcept { return static_cast<std::size_t>(padded_rows()) * padded_cols_; }
  std::int64_t bytes() const noexcept { return static_cast<std::int64_t>(size() * sizeof(float)); }

  float at(int row, int col) const noexcept { return data_[index(row, col)]; }

 private:
  std::size_t index(int row, int col) const noexcept {
    const auto block = static_cast<std::size_t>(row / kBlockRows);
    const auto chunk = static_cast<std::size_t>(col / kLanes);
    return ((block * chunks() + chunk) * kBlockRows + row % kBlockRows) * kLanes + col % kLanes;
  }
  struct Free {
    void operator()(float* p) const noexcept { std::free(p); }
  };
  int rows_ = 0;
  int padded_cols_ = 0;
  std::unique_ptr<float[], Free> data_;
};

}  // namespace robustcap::nn::detail
