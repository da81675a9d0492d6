// The packed layout and the matrix-vector kernels: against a double-precision reference, and every
// kernel path bit-identical to the portable one.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "nn/kernel_test_inputs.h"
#include "nn/matvec.h"
#include "nn/packed_matrix.h"
#include "robustcap/base/error.h"
#include "robustcap/nn/kernel_path.h"

namespace robustcap::nn::detail {
namespace {

using test::supported_paths;
using test::random_vector;

TEST(PackedMatrix, SetColumnsRoundTripsAndPadsWithZeros) {
  std::mt19937 rng(1);
  const int rows = 13, a_cols = 7, b_cols = 21;
  const auto a = random_vector(rows * a_cols, rng);
  const auto b = random_vector(rows * b_cols, rng);
  PackedMatrix m(rows, 16 + round_up(b_cols, kLanes));
  m.set_columns(a.data(), a_cols, 0);
  m.set_columns(b.data(), b_cols, 16);
  EXPECT_EQ(m.padded_rows(), 16);
  EXPECT_EQ(m.padded_cols(), 48);
  EXPECT_EQ(reinterpret_cast<std::uintptr_t>(m.data()) % 64, 0u);
  for (int r = 0; r < m.padded_rows(); ++r) {
    for (int c = 0; c < m.padded_cols(); ++c) {
      float want = 0.0f;
      if (r < rows && c < a_cols) want = a[r * a_cols + c];
      if (r < rows && c >= 16 && c < 16 + b_cols) want = b[r * b_cols + (c - 16)];
      ASSERT_EQ(m.at(r, c), want) << r << "," << c;
    }
  }
  const PackedMatrix copy = m;
  EXPECT_EQ(std::memcmp(copy.data(), m.data(), m.bytes()), 0);
  EXPECT_NE(copy.data(), m.data());
}

struct Size {
  int rows, cols;
};

class MatvecSizes : public ::testing::TestWithParam<Size> {};

TEST_P(MatvecSizes, MatchesDoubleReferenceAndPathsAgreeBitwise) {
  const auto [rows, cols] = GetParam();
  std::mt19937 rng(rows * 1000 + cols);
  const auto w = random_vector(static_cast<std::size_t>(rows) * cols, rng);
  const auto bias = random_vector(rows, rng);
  PackedMatrix m(rows, round_up(cols, kLanes));
  m.set_columns(w.data(), cols, 0);
  std::vector<float> x = random_vector(m.padded_cols(), rng, 2.0f);
  std::fill(x.begin() + cols, x.end(), 0.0f);

  std::vector<float> portable(rows);
  matvec(KernelPath::kPortable, m, x.data(), bias.data(), portable.data());
  for (int r = 0; r < rows; ++r) {
    double ref = bias[r], magnitude = std::abs(bias[r]);
    for (int c = 0; c < cols; ++c) {
      ref += static_cast<double>(w[r * cols + c]) * x[c];
      magnitude += std::abs(static_cast<double>(w[r * cols + c]) * x[c]);
    }
    ASSERT_NEAR(portable[r], ref, 1e-6 * (1.0 + magnitude)) << "row " << r;
  }
  for (KernelPath path : supported_paths()) {
    std::vector<float> y(rows + 1, 12345.0f);  // one sentinel past the end
    matvec(path, m, x.data(), bias.data(), y.data());
    EXPECT_EQ(std::memcmp(y.data(), portable.data(), rows * sizeof(float)), 0) << to_string(path);
    EXPECT_EQ(y[rows], 12345.0f) << to_string(path) << " wrote past the rows";
  }
}

INSTANTIATE_TEST_SUITE_P(OddAndRealWidths, MatvecSizes,
                         ::testing::Values(Size{1, 1}, Size{3, 17}, Size{8, 16}, Size{13, 45}, Size{180, 90},
                                           Size{69, 512}, Size{2048, 1024}));

TEST(Matvec, ColumnGroupsComputeFusedProduct) {
  // [A | B] [x ; h] = A x + B h, with h in its own zero-padded slot: the fused LSTM product.
  std::mt19937 rng(3);
  const int rows = 20, in = 7, hidden = 5;
  const auto a = random_vector(rows * in, rng);
  const auto b = random_vector(rows * hidden, rng);
  const auto bias = random_vector(rows, rng);
  PackedMatrix m(rows, 32);
  m.set_columns(a.data(), in, 0);
  m.set_columns(b.data(), hidden, 16);
  std::vector<float> xh(32, 0.0f);
  const auto x = random_vector(in, rng);
  const auto h = random_vector(hidden, rng);
  std::copy(x.begin(), x.end(), xh.begin());
  std::copy(h.begin(), h.end(), xh.begin() + 16);
  std::vector<float> y(rows);
  matvec(m, xh.data(), bias.data(), y.data());
  for (int r = 0; r < rows; ++r) {
    double ref = bias[r];
    for (int c = 0; c < in; ++c) ref += static_cast<double>(a[r * in + c]) * x[c];
    for (int c = 0; c < hidden; ++c) ref += static_cast<double>(b[r * hidden + c]) * h[c];
    EXPECT_NEAR(y[r], ref, 1e-5);
  }
}

PackedMatrix random_packed_matrix(int rows, int cols, std::mt19937& rng) {
  const auto w = random_vector(rows * cols, rng);
  PackedMatrix m(rows, round_up(cols, kLanes));
  m.set_columns(w.data(), cols, 0);
  return m;
}

// For each count, `count` random inputs through matvec_batch on every supported path must give
// each vector the bits of its single portable product (Matrix: PackedMatrix or PackedBf16Matrix).
template <class Matrix>
void expect_batches_match_single_products(const Matrix& m, int cols, const std::vector<float>& bias,
                                          std::initializer_list<int> counts, std::mt19937& rng) {
  const int rows = m.rows();
  for (int count : counts) {
    std::vector<std::vector<float>> x(count), y(count), single(count);
    std::vector<const float*> xs;
    for (int v = 0; v < count; ++v) {
      x[v] = random_vector(m.padded_cols(), rng);
      std::fill(x[v].begin() + cols, x[v].end(), 0.0f);
      single[v].resize(rows);
      matvec(KernelPath::kPortable, m, x[v].data(), bias.data(), single[v].data());
      xs.push_back(x[v].data());
    }
    for (KernelPath path : supported_paths()) {
      std::vector<float*> ys;
      for (int v = 0; v < count; ++v) {
        y[v].assign(rows, -1.0f);
        ys.push_back(y[v].data());
      }
      matvec_batch(path, m, xs.data(), count, bias.data(), ys.data());
      for (int v = 0; v < count; ++v) {
        EXPECT_EQ(std::memcmp(y[v].data(), single[v].data(), rows * sizeof(float)), 0)
            << to_string(path) << " count " << count << " vector " << v;
      }
    }
  }
}

TEST(MatvecBatch, EachVectorGetsTheBitsOfASingleProduct) {
  std::mt19937 rng(9);
  const int rows = 45, cols = 90;
  const PackedMatrix m = random_packed_matrix(rows, cols, rng);
  const auto bias = random_vector(rows, rng);
  expect_batches_match_single_products(m, cols, bias, {1, 2, 3, 5}, rng);
}

// Wide rows (125 chunks: the fp32 batch kernels walk them in three column segments, each vector's
// accumulators held between segments) and counts past the 16 vectors one window holds, odd ones
// leaving a vector without a partner: every vector must still get its single product's bits, in
// fp32 and in bf16 (whose batches prefetch the next block as they go).
TEST(MatvecBatch, WideRowsInSegmentsAndManyVectorsKeepTheBitsOfASingleProduct) {
  std::mt19937 rng(11);
  const int rows = 21, cols = 1995;
  const PackedMatrix m = random_packed_matrix(rows, cols, rng);
  const auto bias = random_vector(rows, rng);
  ASSERT_EQ(m.chunks(), 125);
  expect_batches_match_single_products(m, cols, bias, {2, 7, 16, 17, 35}, rng);
  expect_batches_match_single_products(PackedBf16Matrix(m), cols, bias, {2, 7, 16, 17}, rng);
}

TEST(KernelPath, NamesRoundTrip) {
  for (auto p : all_kernel_paths()) {
    EXPECT_EQ(parse_kernel_path(to_string(p)), p);
  }
  EXPECT_FALSE(parse_kernel_path("AVX512"));
  EXPECT_FALSE(parse_kernel_path(""));
  EXPECT_TRUE(kernel_path_supported(KernelPath::kPortable));
  EXPECT_TRUE(kernel_path_supported(best_kernel_path()));
}

TEST(KernelPath, SettingSelectsPathOrFallsBackToBest) {
  EXPECT_EQ(kernel_path_for_setting("portable"), KernelPath::kPortable);
  EXPECT_EQ(kernel_path_for_setting(""), best_kernel_path());
  EXPECT_EQ(kernel_path_for_setting("auto"), best_kernel_path());
  EXPECT_EQ(kernel_path_for_setting("sse9"), best_kernel_path());
  for (auto p : supported_paths()) EXPECT_EQ(kernel_path_for_setting(to_string(p)), p);
}

TEST(KernelPath, SetKernelPathSwitchesAndRejectsUnsupported) {
  const KernelPath before = active_kernel_path();
  set_kernel_path(KernelPath::kPortable);
  EXPECT_EQ(active_kernel_path(), KernelPath::kPortable);
  for (auto p : all_kernel_paths()) {
    if (kernel_path_supported(p)) {
      set_kernel_path(p);
      EXPECT_EQ(active_kernel_path(), p);
    } else {
      EXPECT_THROW(set_kernel_path(p), Error);
    }
  }
  set_kernel_path(before);
}

}  // namespace
}  // namespace robustcap::nn::detail
