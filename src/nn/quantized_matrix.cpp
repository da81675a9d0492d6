#include "nn/quantized_matrix.h"

#include <algorithm>
#include <bit>
#include <cassert>
#include <cmath>
#include <cstring>
#include <new>

namespace robustcap::nn::detail {

namespace {

constexpr std::size_t kAlignment = 64;

template <class T>
T* allocate_zeroed(std::size_t count) {
  std::size_t bytes = (count * sizeof(T) + kAlignment - 1) / kAlignment * kAlignment;
  if (bytes == 0) bytes = kAlignment;
  void* p = std::aligned_alloc(kAlignment, bytes);
  if (p == nullptr) throw std::bad_alloc();
  std::memset(p, 0, bytes);
  return static_cast<T*>(p);
}

std::size_t packed_index(int row, int col, int chunks, int lanes) noexcept {
  const auto block = static_cast<std::size_t>(row / kBlockRows);
  const auto chunk = static_cast<std::size_t>(col / lanes);
  return ((block * chunks + chunk) * kBlockRows + row % kBlockRows) * lanes + col % lanes;
}

}  // namespace

std::uint16_t float_to_bf16(float value) noexcept {
  const auto bits = std::bit_cast<std::uint32_t>(value);
  // Round to nearest even on the 16 bits dropped: add 0x7fff plus the lowest kept bit.
  const std::uint32_t rounded = bits + 0x7fffu + ((bits >> 16) & 1u);
  return static_cast<std::uint16_t>(rounded >> 16);
}

float bf16_to_float(std::uint16_t value) noexcept { return std::bit_cast<float>(static_cast<std::uint32_t>(value) << 16); }

namespace {
std::size_t bf16_index(int row, int col, int pairs) noexcept {
  const auto block = static_cast<std::size_t>(row / kBlockRows);
  const auto pair = static_cast<std::size_t>(col / (2 * kLanes));
  return ((block * pairs + pair) * kBlockRows + row % kBlockRows) * kLanes + col % kLanes;
}
}  // namespace

PackedBf16Matrix::PackedBf16Matrix(const PackedMatrix& w) : rows_(w.rows()), padded_cols_(w.padded_cols()) {
  data_.reset(allocate_zeroed<std::uint32_t>(size()));
  // One pass over w's layout (its padding rows and columns are zero): chunk 2m into the low
  // halves, chunk 2m + 1 into the high halves.
  const float* src = w.data();
  const int chunks = w.chunks(), pairs = chunk_pairs();
  constexpr int kChunk = kBlockRows * kLanes;
  for (int block = 0; block < row_blocks(); ++block) {
    for (int m = 0; m < pairs; ++m) {
      const float* lo = src + (static_cast<std::size_t>(block) * chunks + 2 * m) * kChunk;
      std::uint32_t* dst = data_.get() + (static_cast<std::size_t>(block) * pairs + m) * kChunk;
      const bool has_high = 2 * m + 1 < chunks;
      for (int i = 0; i < kChunk; ++i) {
        const std::uint32_t high = has_high ? float_to_bf16(lo[kChunk + i]) : 0u;
        dst[i] = float_to_bf16(lo[i]) | high << 16;
      }
    }
  }
}

float PackedBf16Matrix::at(int row, int col) const noexcept {
  const std::uint32_t word = data_[bf16_index(row, col, chunk_pairs())];
  return bf16_to_float(static_cast<std::uint16_t>((col / kLanes) % 2 == 0 ? word & 0xffffu : word >> 16));
}

PackedInt8Matrix::PackedInt8Matrix(const PackedMatrix& w, std::span<const Int8Group> groups)
    : rows_(w.rows()), group_count_(static_cast<int>(groups.size())) {
  assert(!groups.empty() && groups.size() <= kMaxInt8Groups);
  int q_column = 0;
  for (int g = 0; g < group_count_; ++g) {
    groups_[g] = groups[g];
    groups_[g].q_column = q_column;
    assert(g == 0 || groups[g].column >= groups[g - 1].column + groups[g - 1].cols);
    assert(groups[g].column + groups[g].cols <= w.padded_cols());
    q_column += groups_[g].chunks() * kInt8Lanes;
  }
  padded_cols_ = q_column;
  const std::size_t per_group = static_cast<std::size_t>(padded_rows());
  data_.reset(allocate_zeroed<std::int8_t>(size()));
  scales_.reset(allocate_zeroed<float>(per_group * group_count_));
  offset_sums_.reset(allocate_zeroed<std::int32_t>(per_group * group_count_));
  // Block by block through w's layout, in its memory order: one pass for the row maxima, one to
  // quantise. A group's chunks are whole (its column starts on a chunk boundary and w is zero
  // past its columns), so zeros in them change neither the maxima nor q.
  const float* src = w.data();
  const int chunks = w.chunks();
  const int q_chunks = padded_cols_ / kInt8Lanes;
  constexpr float kRound = 12582912.0f;  // 1.5 * 2^23: adding it rounds to an integer, half to even
  for (int g = 0; g < group_count_; ++g) {
    const Int8Group& group = groups_[g];
    assert(group.column % kLanes == 0);
    const int first_chunk = group.column / kLanes;
    const int group_chunks = round_up(group.cols, kLanes) / kLanes;
    for (int block = 0; block < row_blocks(); ++block) {
      const float* block_src = src + (static_cast<std::size_t>(block) * chunks + first_chunk) * kBlockRows * kLanes;
      float max_abs[kBlockRows] = {};
      for (int k = 0; k < group_chunks; ++k) {
        for (int r = 0; r < kBlockRows; ++r) {
          const float* row = block_src + (static_cast<std::size_t>(k) * kBlockRows + r) * kLanes;
          for (int j = 0; j < kLanes; ++j) max_abs[r] = std::max(max_abs[r], std::abs(row[j]));
        }
      }
      float scale[kBlockRows];
      std::int32_t sum[kBlockRows] = {};
      for (int r = 0; r < kBlockRows; ++r) scale[r] = max_abs[r] / 127.0f;
      std::int8_t* block_dst = data_.get() + static_cast<std::size_t>(block) * q_chunks * kBlockRows * kInt8Lanes;
      for (int k = 0; k < group_chunks; ++k) {
        const int q_col = group.q_column + k * kLanes;  // 16 int8 columns, inside one 64-column chunk
        for (int r = 0; r < kBlockRows; ++r) {
          if (!(max_abs[r] > 0.0f)) continue;
          const float* row = block_src + (static_cast<std::size_t>(k) * kBlockRows + r) * kLanes;
          std::int8_t* dst = block_dst + (static_cast<std::size_t>(q_col / kInt8Lanes) * kBlockRows + r) * kInt8Lanes +
                             q_col % kInt8Lanes;
          for (int j = 0; j < kLanes; ++j) {
            float q = row[j] / scale[r];
            q = q > 127.0f ? 127.0f : q;
            q = q < -127.0f ? -127.0f : q;
            q = (q + kRound) - kRound;
            dst[j] = static_cast<std::int8_t>(static_cast<int>(q));
            sum[r] += dst[j];
          }
        }
      }
      for (int r = 0; r < kBlockRows; ++r) {
        const std::size_t row = static_cast<std::size_t>(block) * kBlockRows + r;
        scales_[g * per_group + row] = scale[r];
        offset_sums_[g * per_group + row] = 128 * sum[r];
      }
    }
  }
}

std::int8_t PackedInt8Matrix::q(int row, int q_col) const noexcept {
  return data_[packed_index(row, q_col, chunks(), kInt8Lanes)];
}

}  // namespace robustcap::nn::detail
