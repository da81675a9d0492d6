#include "nn/packed_matrix.h"

#include <sys/mman.h>

#include <algorithm>
#include <cassert>
#include <cstdint>
#include <cstring>
#include <new>

namespace robustcap::nn::detail {

namespace {
// 64-byte alignment: every chunk is one cache line, and the AVX-512 path loads it in one aligned load.
constexpr std::size_t kAlignment = 64;

// Matrices this large go on 2 MB pages where the kernel offers them: one page fault per 2 MB
// instead of 512 when the weights are packed at load, and fewer TLB misses in every step's stream.
constexpr std::size_t kHugePage = std::size_t{2} << 20;

float* allocate_zeroed(std::size_t count) {
  std::size_t bytes = (count * sizeof(float) + kAlignment - 1) / kAlignment * kAlignment;
  if (bytes == 0) bytes = kAlignment;
  const bool huge = bytes >= 2 * kHugePage;
  if (huge) bytes = (bytes + kHugePage - 1) / kHugePage * kHugePage;
  void* p = std::aligned_alloc(huge ? kHugePage : kAlignment, bytes);
  if (p == nullptr) throw std::bad_alloc();
  if (huge) ::madvise(p, bytes, MADV_HUGEPAGE);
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

bool PackedMatrix::set_columns(const float* row_major, int src_cols, int col_offset) {
  return set_columns_from_bytes(row_major, src_cols, col_offset);
}

bool PackedMatrix::set_columns_from_bytes(const void* row_major_f32, int src_cols, int col_offset) {
  assert(col_offset >= 0 && col_offset + src_cols <= padded_cols_);
  const auto* src = static_cast<const unsigned char*>(row_major_f32);
  auto source = [&](int r, int c) { return src + (static_cast<std::size_t>(r) * src_cols + c) * sizeof(float); };
  std::uint32_t exponents = 0;  // OR over the values of "exponent all ones" (inf or NaN)
  auto check = [&exponents](const float* v, int n) {
    for (int j = 0; j < n; ++j) {
      std::uint32_t bits;
      std::memcpy(&bits, v + j, sizeof bits);
      exponents |= static_cast<std::uint32_t>((bits & 0x7f800000u) == 0x7f800000u);
    }
  };
  if (col_offset % kLanes != 0) {
    for (int r = 0; r < rows_; ++r) {
      for (int c = 0; c < src_cols; ++c) {
        float* dst = &data_[index(r, col_offset + c)];
        std::memcpy(dst, source(r, c), sizeof(float));
        check(dst, 1);
      }
    }
    return exponents == 0;
  }
  // Block by block, chunk by chunk: the writes are one forward stream, the reads kBlockRows
  // forward streams (one per row of the block), a cache line at a time.
  const int first_chunk = col_offset / kLanes;
  for (int block = 0; block < row_blocks(); ++block) {
    const int r0 = block * kBlockRows;
    const int block_rows = std::min(kBlockRows, rows_ - r0);
    for (int c = 0; c < src_cols; c += kLanes) {
      const int lanes = std::min(kLanes, src_cols - c);
      float* dst = data_.get() + ((static_cast<std::size_t>(block) * chunks() + first_chunk + c / kLanes) * kBlockRows) * kLanes;
      for (int r = 0; r < block_rows; ++r) {
        std::memcpy(dst + r * kLanes, source(r0 + r, c), static_cast<std::size_t>(lanes) * sizeof(float));
        check(dst + r * kLanes, kLanes);  // the lanes past `lanes` are zero
      }
    }
  }
  return exponents == 0;
}

}  // namespace robustcap::nn::detail
