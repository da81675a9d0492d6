#include "nn/packed_matrix.h"

#include <cassert>
#include <cstring>
#include <new>

namespace robustcap::nn::detail {

namespace {
// 64-byte alignment: every chunk is one cache line, and the AVX-512 path loads it in one aligned load.
constexpr std::size_t kAlignment = 64;

float* allocate_zeroed(std::size_t count) {
  std::size_t bytes = (count * sizeof(float) + kAlignment - 1) / kAlignment * kAlignment;
  if (bytes == 0) bytes = kAlignment;
  void* p = std::aligned_alloc(kAlignment, bytes);
  if (p == nullptr) throw std::bad_alloc();
  std::memset(p, 0, bytes);
  return static_cast<float*>(p);
}
}  // namespace

PackedMatrix::PackedMatrix(int rows, int padded_cols) : rows_(rows), padded_cols_(padded_cols) {
  assert(rows >= 0 && padded_cols >= 0 && padded_cols % kLanes == 0);
  data_.reset(allocate_zeroed(size()));
}

PackedMatrix::PackedMatrix(const PackedMatrix& other) : rows_(other.rows_), padded_cols_(other.padded_cols_) {
  data_.reset(allocate_zeroed(size()));
  if (size() > 0) std::memcpy(data_.get(), other.data_.get(), size() * sizeof(float));
}

PackedMatrix& PackedMatrix::operator=(const PackedMatrix& other) {
  if (this != &other) {
    PackedMatrix copy(other);
    *this = std::move(copy);
  }
  return *this;
}

void PackedMatrix::set_columns(const float* row_major, int src_cols, int col_offset) {
  assert(col_offset >= 0 && col_offset + src_cols <= padded_cols_);
  for (int r = 0; r < rows_; ++r) {
    for (int c = 0; c < src_cols; ++c) {
      data_[index(r, col_offset + c)] = row_major[static_cast<std::size_t>(r) * src_cols + c];
    }
  }
}

}  // namespace robustcap::nn::detail
