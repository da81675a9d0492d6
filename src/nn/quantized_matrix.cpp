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
  const int pairs = chunk_pairs();
  for (int r = 0; r < padded_rows(); ++r) {
    for (int c = 0; c < padded_cols_; ++c) {
      const std::uint32_t half = float_to_bf16(r < rows_ ? w.at(r, c) : 0.0f);
      data_[bf16_index(r, c, pairs)] |= (c / kLanes) % 2 == 0 ? half : half << 16;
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
  for (int g = 0; g < group_count_; ++g) {
    const Int8Group& group = groups_[g];
    for (int r = 0; r < rows_; ++r) {
      float max_abs = 0.0f;
      for (int c = 0; c < group.cols; ++c) max_abs = std::max(max_abs, std::abs(w.at(r, group.column + c)));
      const float scale = max_abs / 127.0f;
      std::int32_t sum = 0;
      for (int c = 0; c < group.cols && max_abs > 0.0f; ++c) {
        const float q = std::clamp(std::nearbyint(w.at(r, group.column + c) / scale), -127.0f, 127.0f);
        const auto qi = static_cast<std::int8_t>(q);
        data_[packed_index(r, group.q_column + c, chunks(), kInt8Lanes)] = qi;
        sum += qi;
      }
      scales_[g * per_group + r] = scale;
      offset_sums_[g * per_group + r] = 128 * sum;
    }
  }
}

std::int8_t PackedInt8Matrix::q(int row, int q_col) const noexcept {
  return data_[packed_index(row, q_col, chunks(), kInt8Lanes)];
}

}  // namespace robustcap::nn::detail
