// The bf16 and int8 weight paths: the kernels against independent scalar references and
// bit-identical on every kernel path (edges: rows and columns off the block sizes, zero inputs),
// step_batch == step per precision, with_precision(kFp32) the same net, and the quantisation error
// against fp32 bounded.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "nn/kernel_test_inputs.h"
#include "nn/matvec.h"
#include "nn/packed_matrix.h"
#include "nn/quantized_matrix.h"
#include "nn/recurrent_net_impl.h"
#include "robustcap/base/error.h"
#include "robustcap/nn/block_shape.h"
#include "robustcap/nn/kernel_path.h"
#include "robustcap/nn/precision.h"
#include "robustcap/nn/recurrent_net.h"

namespace robustcap::nn {
namespace {

using detail::Int8Group;
using detail::kInt8Lanes;
using detail::kLanes;
using detail::PackedBf16Matrix;
using detail::PackedInt8Matrix;
using detail::PackedMatrix;
using detail::round_up;

using test::supported_paths;
using test::random_vector;

bool same_bits(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

TEST(Precision, NamesRoundTrip) {
  for (auto p : {Precision::kFp32, Precision::kBf16, Precision::kInt8}) EXPECT_EQ(parse_precision(to_string(p)), p);
  EXPECT_EQ(to_string(Precision::kBf16), "bf16");
  EXPECT_FALSE(parse_precision("INT8"));
  EXPECT_FALSE(parse_precision("fp16"));
  EXPECT_FALSE(parse_precision(""));
}

TEST(Bf16, RoundsToNearestEven) {
  EXPECT_EQ(detail::float_to_bf16(1.0f), 0x3f80);
  // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: to even (1); 1 + 3 * 2^-8 to even (1 + 2^-6).
  EXPECT_EQ(detail::bf16_to_float(detail::float_to_bf16(1.0f + 0x1p-8f)), 1.0f);
  EXPECT_EQ(detail::bf16_to_float(detail::float_to_bf16(1.0f + 3 * 0x1p-8f)), 1.0f + 0x1p-6f);
  EXPECT_EQ(detail::bf16_to_float(detail::float_to_bf16(1.0f + 0x1p-8f + 0x1p-20f)), 1.0f + 0x1p-7f);
  EXPECT_EQ(detail::bf16_to_float(detail::float_to_bf16(-2.5f)), -2.5f);
  EXPECT_EQ(detail::float_to_bf16(-0.0f), 0x8000);
}

struct Size {
  int rows, cols;
};

class Bf16Sizes : public ::testing::TestWithParam<Size> {};

// The bf16 product as matvec.h specifies it, written out in scalars: the bf16-rounded weights, 16
// lanes (lane j takes columns j, j + 16, ...), one fused multiply-add per product in column order,
// the lanes reduced by the tree (j + 8, + 4, + 2, + 1), then the bias.
std::vector<float> bf16_reference(const std::vector<float>& rounded, int rows, int cols, const std::vector<float>& x,
                                  const std::vector<float>& bias) {
  std::vector<float> y(rows);
  for (int r = 0; r < rows; ++r) {
    float lanes[16] = {};
    for (int c = 0; c < cols; ++c) {
      lanes[c % 16] = std::fma(rounded[static_cast<std::size_t>(r) * cols + c], x[c], lanes[c % 16]);
    }
    for (int width = 8; width >= 1; width /= 2) {
      for (int j = 0; j < width; ++j) lanes[j] += lanes[j + width];
    }
    y[r] = lanes[0] + bias[r];
  }
  return y;
}

// Every path gives the bits of that reference, single and batched, and stays within float rounding
// of the fp32 kernel on the same rounded weights (which rounds each product before adding it).
TEST_P(Bf16Sizes, EqualsFusedScalarReferenceOnEveryPath) {
  const auto [rows, cols] = GetParam();
  std::mt19937 rng(rows * 1000 + cols);
  const auto w = random_vector(static_cast<std::size_t>(rows) * cols, rng);
  const auto bias = random_vector(rows, rng);
  PackedMatrix m(rows, round_up(cols, kLanes));
  m.set_columns(w.data(), cols, 0);
  const PackedBf16Matrix b(m);
  std::vector<float> rounded(w.size());
  for (std::size_t i = 0; i < w.size(); ++i) rounded[i] = detail::bf16_to_float(detail::float_to_bf16(w[i]));
  PackedMatrix mr(rows, round_up(cols, kLanes));
  mr.set_columns(rounded.data(), cols, 0);
  EXPECT_EQ(b.bytes(), static_cast<std::int64_t>(m.padded_rows()) * round_up(m.padded_cols(), 2 * kLanes) * 2);
  for (int r = 0; r < rows; ++r) ASSERT_EQ(b.at(r, cols - 1), rounded[static_cast<std::size_t>(r) * cols + cols - 1]);

  constexpr int kCount = 5;
  std::vector<std::vector<float>> x(kCount);
  for (auto& v : x) {
    v = random_vector(m.padded_cols(), rng, 2.0f);
    std::fill(v.begin() + cols, v.end(), 0.0f);
  }
  std::fill(x[1].begin(), x[1].end(), 0.0f);  // a zero input: y = bias
  std::vector<std::vector<float>> want(kCount);
  for (int v = 0; v < kCount; ++v) {
    want[v] = bf16_reference(rounded, rows, cols, x[v], bias);
    std::vector<float> fp32(rows);
    detail::matvec(KernelPath::kPortable, mr, x[v].data(), bias.data(), fp32.data());
    for (int r = 0; r < rows; ++r) {
      double magnitude = std::fabs(bias[r]);
      for (int c = 0; c < cols; ++c) magnitude += std::fabs(rounded[static_cast<std::size_t>(r) * cols + c] * x[v][c]);
      EXPECT_NEAR(want[v][r], fp32[r], 1e-6 * magnitude) << "row " << r;
    }
  }
  EXPECT_TRUE(same_bits(want[1], bias));
  for (KernelPath path : supported_paths()) {
    SCOPED_TRACE(std::string(to_string(path)));
    std::vector<float> y(rows, -1.0f);
    detail::matvec(path, b, x[0].data(), bias.data(), y.data());
    EXPECT_TRUE(same_bits(y, want[0]));
    std::vector<std::vector<float>> ys(kCount, std::vector<float>(rows, -1.0f));
    std::vector<const float*> xs;
    std::vector<float*> yp;
    for (int v = 0; v < kCount; ++v) {
      xs.push_back(x[v].data());
      yp.push_back(ys[v].data());
    }
    detail::matvec_batch(path, b, xs.data(), kCount, bias.data(), yp.data());
    for (int v = 0; v < kCount; ++v) EXPECT_TRUE(same_bits(ys[v], want[v])) << "vector " << v;
  }
}

INSTANTIATE_TEST_SUITE_P(Shapes, Bf16Sizes,
                         ::testing::Values(Size{1, 1}, Size{8, 16}, Size{13, 21}, Size{33, 130}, Size{64, 512},
                                           Size{5, 1001}));

// ---------------------------------------------------------------------------------------------
// int8

// A matrix of `rows` x [group 0 | group 1] (group 1 starting at round_up(cols0, kLanes), as in a
// fused LSTM layer), its PackedMatrix and its int8 copy.
struct Int8Case {
  int rows = 0;
  std::vector<Int8Group> groups;
  PackedMatrix m;
  PackedInt8Matrix q;
  std::vector<float> bias;
};

Int8Case make_int8_case(int rows, int cols0, int cols1, std::mt19937& rng) {
  Int8Case c;
  c.rows = rows;
  c.groups.push_back({0, cols0, 0});
  int padded = round_up(cols0, kLanes);
  if (cols1 > 0) {
    c.groups.push_back({padded, cols1, 0});
    padded += round_up(cols1, kLanes);
  }
  c.m = PackedMatrix(rows, padded);
  const auto w0 = random_vector(static_cast<std::size_t>(rows) * cols0, rng, 0.3f);
  c.m.set_columns(w0.data(), cols0, 0);
  if (cols1 > 0) {
    auto w1 = random_vector(static_cast<std::size_t>(rows) * cols1, rng, 3.0f);  // another range
    for (int c1 = 0; c1 < cols1; ++c1) w1[c1] = 0.0f;                             // row 0 of group 1: all zero
    c.m.set_columns(w1.data(), cols1, c.groups[1].column);
  }
  c.q = PackedInt8Matrix(c.m, c.groups);
  c.bias = random_vector(rows, rng);
  return c;
}

// The documented formula, scalar, from the quantised weights and an independent quantisation.
std::vector<float> int8_reference(const Int8Case& c, const std::vector<float>& x) {
  std::vector<float> y(c.rows);
  std::vector<std::int8_t> xq(c.q.padded_cols(), 99);
  float sx[2] = {};
  for (int g = 0; g < c.q.group_count(); ++g) {
    const Int8Group& group = c.q.group(g);
    float max_abs = 0.0f;
    for (int i = 0; i < group.cols; ++i) max_abs = std::max(max_abs, std::abs(x[group.column + i]));
    sx[g] = max_abs / 127.0f;
    for (int i = 0; i < group.cols; ++i) {
      xq[group.q_column + i] =
          max_abs == 0.0f ? 0 : static_cast<std::int8_t>(std::nearbyint(x[group.column + i] * (127.0f / max_abs)));
    }
  }
  for (int r = 0; r < c.rows; ++r) {
    float v = 0.0f;
    for (int g = 0; g < c.q.group_count(); ++g) {
      const Int8Group& group = c.q.group(g);
      std::int64_t dot = 0;
      for (int i = 0; i < group.cols; ++i) dot += c.q.q(r, group.q_column + i) * xq[group.q_column + i];
      const float term = static_cast<float>(dot) * (c.q.scales(g)[r] * sx[g]);
      v = g == 0 ? term : v + term;
    }
    y[r] = v + c.bias[r];
  }
  return y;
}

struct Int8Size {
  int rows, cols0, cols1;
};

class Int8Sizes : public ::testing::TestWithParam<Int8Size> {};

TEST_P(Int8Sizes, MatchesScalarFormulaBitwiseOnEveryPath) {
  const auto [rows, cols0, cols1] = GetParam();
  std::mt19937 rng(rows * 7919 + cols0 * 31 + cols1);
  const Int8Case c = make_int8_case(rows, cols0, cols1, rng);
  EXPECT_EQ(c.q.padded_cols() % kInt8Lanes, 0);
  // Weight quantisation: per row and group, max |q| = 127 (unless the row is zero), q w-scaled
  // within half a step of w.
  for (int g = 0; g < c.q.group_count(); ++g) {
    const Int8Group& group = c.q.group(g);
    for (int r = 0; r < rows; ++r) {
      int max_q = 0;
      for (int i = 0; i < group.cols; ++i) {
        const float w = c.m.at(r, group.column + i);
        const int q = c.q.q(r, group.q_column + i);
        max_q = std::max(max_q, std::abs(q));
        ASSERT_LE(std::abs(q * c.q.scales(g)[r] - w), 0.5001f * c.q.scales(g)[r] + 1e-30f);
      }
      if (g == 1 && r == 0) {
        EXPECT_EQ(max_q, 0);
        EXPECT_EQ(c.q.scales(g)[r], 0.0f);
      } else {
        EXPECT_EQ(max_q, 127);
      }
    }
  }

  constexpr int kCount = 19;  // more than one pass of the batch kernel
  std::vector<std::vector<float>> x(kCount);
  for (int v = 0; v < kCount; ++v) {
    x[v] = random_vector(c.m.padded_cols(), rng, v % 3 == 0 ? 0.01f : 4.0f);
    for (std::size_t i = 0; i < x[v].size(); ++i) {
      const bool in_group = (i < static_cast<std::size_t>(cols0)) ||
                            (cols1 > 0 && i >= static_cast<std::size_t>(c.groups[1].column) &&
                             i < static_cast<std::size_t>(c.groups[1].column + cols1));
      if (!in_group) x[v][i] = 0.0f;
    }
  }
  std::fill(x[1].begin(), x[1].end(), 0.0f);                       // all zero: y = bias
  if (cols1 > 0) std::fill(x[2].begin() + c.groups[1].column, x[2].end(), 0.0f);  // h part zero
  std::vector<std::vector<float>> want(kCount);
  for (int v = 0; v < kCount; ++v) want[v] = int8_reference(c, x[v]);
  EXPECT_TRUE(same_bits(want[1], c.bias));

  for (KernelPath path : supported_paths()) {
    SCOPED_TRACE(std::string(to_string(path)));
    std::vector<std::int8_t> scratch(c.q.scratch_bytes(), 55);
    for (int v = 0; v < kCount; ++v) {
      std::vector<float> y(rows, -1.0f);
      detail::matvec(path, c.q, x[v].data(), c.bias.data(), scratch.data(), y.data());
      ASSERT_TRUE(same_bits(y, want[v])) << "vector " << v;
    }
    std::vector<std::vector<float>> ys(kCount, std::vector<float>(rows, -1.0f));
    std::vector<std::vector<std::int8_t>> scratches(kCount, std::vector<std::int8_t>(c.q.scratch_bytes(), 55));
    std::vector<const float*> xs;
    std::vector<float*> yp;
    std::vector<std::int8_t*> qp;
    for (int v = 0; v < kCount; ++v) {
      xs.push_back(x[v].data());
      yp.push_back(ys[v].data());
      qp.push_back(scratches[v].data());
    }
    detail::matvec_batch(path, c.q, xs.data(), kCount, c.bias.data(), qp.data(), yp.data());
    for (int v = 0; v < kCount; ++v) ASSERT_TRUE(same_bits(ys[v], want[v])) << "batched vector " << v;
  }
}

// |y_int8 - y_fp32| per row within the bound of the two roundings: each weight moves by at most
// s_w / 2 and each input by at most s_x / 2.
TEST_P(Int8Sizes, ErrorAgainstFp32WithinQuantisationBound) {
  const auto [rows, cols0, cols1] = GetParam();
  std::mt19937 rng(rows + cols0 + cols1);
  const Int8Case c = make_int8_case(rows, cols0, cols1, rng);
  std::vector<float> x = random_vector(c.m.padded_cols(), rng, 1.5f);
  std::vector<float> fp32(rows), int8(rows);
  std::vector<std::int8_t> scratch(c.q.scratch_bytes());
  detail::matvec(KernelPath::kPortable, c.m, x.data(), c.bias.data(), fp32.data());
  detail::matvec(c.q, x.data(), c.bias.data(), scratch.data(), int8.data());
  for (int r = 0; r < rows; ++r) {
    double bound = 1e-5 * (1.0 + std::abs(fp32[r]));
    for (int g = 0; g < c.q.group_count(); ++g) {
      const Int8Group& group = c.q.group(g);
      double max_x = 0.0, sum_w = 0.0, sum_x = 0.0;
      for (int i = 0; i < group.cols; ++i) {
        max_x = std::max(max_x, double(std::abs(x[group.column + i])));
        sum_w += std::abs(c.m.at(r, group.column + i));
        sum_x += std::abs(x[group.column + i]);
      }
      const double sx = max_x / 127.0, sw = c.q.scales(g)[r];
      bound += 0.5 * sx * sum_w + 0.5 * sw * sum_x + 0.25 * sw * sx * group.cols;
    }
    EXPECT_LE(std::abs(double(int8[r]) - fp32[r]), bound) << "row " << r;
  }
}

INSTANTIATE_TEST_SUITE_P(Shapes, Int8Sizes,
                         ::testing::Values(Int8Size{1, 1, 0}, Int8Size{8, 64, 0}, Int8Size{13, 63, 0},
                                           Int8Size{9, 65, 0}, Int8Size{33, 130, 45}, Int8Size{20, 16, 16},
                                           Int8Size{64, 256, 256}, Int8Size{7, 1001, 3}));

TEST(Int8, QuantiseSymmetricRoundsHalfToEvenAndHandlesZero) {
  std::vector<std::int8_t> q(64, 7);
  const std::vector<float> zeros(5, 0.0f);
  EXPECT_EQ(detail::quantise_symmetric(zeros.data(), 5, q.data(), 64), 0.0f);
  EXPECT_TRUE(std::all_of(q.begin(), q.end(), [](std::int8_t v) { return v == 0; }));
  // max 127 -> inverse scale 1: 0.5 -> 0, 1.5 -> 2, -2.5 -> -2, -127 -> -127.
  const std::vector<float> x = {127.0f, 0.5f, 1.5f, -2.5f, -127.0f, 3.49f};
  EXPECT_EQ(detail::quantise_symmetric(x.data(), 6, q.data(), 64), 1.0f);
  EXPECT_EQ(q[0], 127);
  EXPECT_EQ(q[1], 0);
  EXPECT_EQ(q[2], 2);
  EXPECT_EQ(q[3], -2);
  EXPECT_EQ(q[4], -127);
  EXPECT_EQ(q[5], 3);
  EXPECT_TRUE(std::all_of(q.begin() + 6, q.end(), [](std::int8_t v) { return v == 0; }));

  // 40 values: two 16-lane blocks and a tail of 8, with the largest |x| (a negative, -0 and the
  // ties) in the vector blocks: the same rounding lane by lane as one value at a time.
  std::vector<float> wide(40);
  for (int i = 0; i < 40; ++i) wide[i] = 0.25f * static_cast<float>(i % 9) - 1.0f;
  wide[3] = 0.5f, wide[7] = 1.5f, wide[12] = -2.5f, wide[17] = -0.0f, wide[21] = -127.0f, wide[30] = 3.5f;
  std::vector<std::int8_t> wq(64, 7);
  EXPECT_EQ(detail::quantise_symmetric(wide.data(), 40, wq.data(), 64), 1.0f);
  for (int i = 0; i < 40; ++i) {
    EXPECT_EQ(wq[i], static_cast<std::int8_t>(std::nearbyint(wide[i]))) << "value " << i;
  }
  EXPECT_TRUE(std::all_of(wq.begin() + 40, wq.end(), [](std::int8_t v) { return v == 0; }));
}

// ---------------------------------------------------------------------------------------------
// RecurrentNet::with_precision

const BlockShape kShape{37, 45, 11, 2, {69, 24, 40}};  // widths off every block size, with init_net

RecurrentNet fixture_net() { return RecurrentNet::from_tensors(random_block_tensors(kShape, "net", 11), "net"); }

// A sequence's outputs, [steps, output_size], with an init_net feedback at step 3.
std::vector<float> run(const RecurrentNet& net, int steps, std::uint32_t seed) {
  std::mt19937 rng(seed);
  RecurrentState state(net);
  std::vector<float> outputs(static_cast<std::size_t>(steps) * net.output_size());
  const auto joints = random_vector(net.init_input_size(), rng);
  for (int t = 0; t < steps; ++t) {
    if (t == 3) set_state_from_init_net(net, state, joints);
    const auto in = random_vector(net.input_size(), rng);
    step(net, state, in, std::span<float>(outputs.data() + t * net.output_size(), net.output_size()));
  }
  return outputs;
}

TEST(WithPrecision, Fp32IsTheSameNet) {
  const RecurrentNet net = fixture_net();
  EXPECT_EQ(net.precision(), Precision::kFp32);
  const RecurrentNet same = net.with_precision(Precision::kFp32);
  EXPECT_EQ(&same.impl(), &net.impl());
  EXPECT_EQ(same.step_bytes(), net.step_bytes());
  EXPECT_TRUE(same_bits(run(same, 12, 5), run(net, 12, 5)));
  // A state made for the original steps the returned net.
  RecurrentState state(net);
  std::vector<float> in(net.input_size(), 0.5f), out(net.output_size());
  step(same, state, in, out);
}

TEST(WithPrecision, ConvertsOnceAndReportsItsBytes) {
  const RecurrentNet net = fixture_net();
  const RecurrentNet bf16 = net.with_precision(Precision::kBf16);
  const RecurrentNet int8 = net.with_precision(Precision::kInt8);
  EXPECT_EQ(bf16.precision(), Precision::kBf16);
  EXPECT_EQ(int8.precision(), Precision::kInt8);
  for (const RecurrentNet* n : {&bf16, &int8}) {
    EXPECT_EQ(n->input_size(), net.input_size());
    EXPECT_EQ(n->hidden_size(), net.hidden_size());
    EXPECT_EQ(n->output_size(), net.output_size());
    EXPECT_EQ(n->num_layers(), net.num_layers());
    EXPECT_EQ(n->has_init_net(), net.has_init_net());
    EXPECT_EQ(n->init_input_size(), net.init_input_size());
    EXPECT_EQ(n->parameter_count(), net.parameter_count());
  }
  // bf16: half the weight bytes of fp32 (same layout), the biases in fp32.
  const auto& m = net.impl();
  std::int64_t bias = static_cast<std::int64_t>(m.linear1.bias.size() + m.linear2.bias.size()) * 4;
  for (const auto& l : m.lstm) bias += static_cast<std::int64_t>(l.bias.size()) * 4;
  const auto& b = bf16.impl();
  std::int64_t bf16_bytes = bias + b.linear1.weight_bf16.bytes() + b.linear2.weight_bf16.bytes();
  for (const auto& l : b.lstm) bf16_bytes += l.fused_bf16.bytes();
  EXPECT_EQ(bf16.step_bytes(), bf16_bytes);
  EXPECT_LE(bf16.step_bytes() - bias, (net.step_bytes() - bias) / 2 + 64 * 1024);
  const auto& q = int8.impl();
  // int8: the LSTM layers in int8, linear1 and linear2 in bf16 (LinearLayer::precision).
  std::int64_t int8_bytes = bias + q.linear1.weight_bf16.bytes() + q.linear2.weight_bf16.bytes();
  for (const auto& l : q.lstm) int8_bytes += l.fused_int8.bytes();
  EXPECT_EQ(int8.step_bytes(), int8_bytes);
  EXPECT_EQ(q.lstm[0].fused_int8.group_count(), 2);
  EXPECT_EQ(q.linear1.precision, Precision::kBf16);
  EXPECT_EQ(q.linear2.precision, Precision::kBf16);
  EXPECT_EQ(q.linear1.weight_int8.bytes(), 0);
  EXPECT_EQ(b.linear1.precision, Precision::kBf16);
  // Already converted: the same net back, and no second rounding.
  EXPECT_EQ(&int8.with_precision(Precision::kInt8).impl(), &int8.impl());
  EXPECT_THROW((void)int8.with_precision(Precision::kBf16), Error);
  EXPECT_THROW((void)bf16.with_precision(Precision::kFp32), Error);
}

class NetPrecision : public ::testing::TestWithParam<Precision> {};

TEST_P(NetPrecision, EveryKernelPathGivesTheSameBits) {
  const RecurrentNet net = fixture_net().with_precision(GetParam());
  const KernelPath before = active_kernel_path();
  std::vector<float> first;
  for (KernelPath path : supported_paths()) {
    set_kernel_path(path);
    const auto outputs = run(net, 15, 3);
    if (first.empty()) {
      first = outputs;
    } else {
      EXPECT_TRUE(same_bits(outputs, first)) << to_string(path) << " differs from " << to_string(supported_paths()[0]);
    }
  }
  set_kernel_path(before);
}

TEST_P(NetPrecision, StepBatchGivesTheBitsOfStep) {
  const RecurrentNet net = fixture_net().with_precision(GetParam());
  const KernelPath before = active_kernel_path();
  for (KernelPath path : supported_paths()) {
    SCOPED_TRACE(std::string(to_string(path)));
    set_kernel_path(path);
    const int streams = kMaxStepBatch + 3, steps = 6;
    std::mt19937 rng(17);
    std::vector<RecurrentState> singles(streams, RecurrentState(net)), batched(streams, RecurrentState(net));
    std::vector<RecurrentState*> pointers;
    for (auto& s : batched) pointers.push_back(&s);
    for (int t = 0; t < steps; ++t) {
      auto in = random_vector(static_cast<std::size_t>(streams) * net.input_size(), rng);
      // One stream's input all zero, one tiny, one large: different activation scales per stream.
      std::fill(in.begin(), in.begin() + net.input_size(), 0.0f);
      for (int i = 0; i < net.input_size(); ++i) {
        in[net.input_size() + i] *= 1e-6f;
        in[2 * net.input_size() + i] *= 1e3f;
      }
      std::vector<float> out(static_cast<std::size_t>(streams) * net.output_size());
      step_batch(net, pointers, in, out);
      for (int s = 0; s < streams; ++s) {
        std::vector<float> single(net.output_size());
        step(net, singles[s], std::span<const float>(in.data() + s * net.input_size(), net.input_size()), single);
        ASSERT_EQ(std::memcmp(single.data(), out.data() + s * net.output_size(), single.size() * sizeof(float)), 0)
            << "step " << t << " stream " << s;
      }
    }
  }
  set_kernel_path(before);
}

// Relative output error against fp32 over a sequence: small and finite (the joint-angle
// bounds are measured on real weights by the benchmark suite; this is the looser fixture bound).
TEST_P(NetPrecision, OutputsStayCloseToFp32) {
  const BlockShape shape{72, 256, 69, 2, {}};  // rnn2-like, narrower
  const RecurrentNet net = RecurrentNet::from_tensors(random_block_tensors(shape, "net", 3), "net");
  const RecurrentNet converted = net.with_precision(GetParam());
  std::mt19937 rng(8);
  RecurrentState fp32_state(net), state(converted);
  std::vector<float> a(net.output_size()), b(net.output_size());
  double err2 = 0.0, ref2 = 0.0;
  for (int t = 0; t < 50; ++t) {
    const auto in = random_vector(net.input_size(), rng, 2.0f);
    step(net, fp32_state, in, a);
    step(converted, state, in, b);
    for (std::size_t i = 0; i < a.size(); ++i) {
      ASSERT_TRUE(std::isfinite(b[i]));
      err2 += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
      ref2 += double(a[i]) * a[i];
    }
  }
  const double relative = std::sqrt(err2 / ref2);
  const double bound = GetParam() == Precision::kBf16 ? 0.01 : GetParam() == Precision::kInt8 ? 0.04 : 0.0;
  EXPECT_LE(relative, bound);
  if (GetParam() != Precision::kFp32) {
    EXPECT_GT(relative, 0.0);  // it did convert
  }
  RecordProperty("relative_error", std::to_string(relative));
  std::printf("%s: relative output error against fp32 %.3g\n", to_string(GetParam()).data(), relative);
}

INSTANTIATE_TEST_SUITE_P(Precisions, NetPrecision, ::testing::Values(Precision::kFp32, Precision::kBf16, Precision::kInt8),
                         [](const auto& info) { return std::string(to_string(info.param)); });

}  // namespace
}  // namespace robustcap::nn
