// The vectorisable activations and the LSTM cell update: accuracy against libm, and every kernel
// path bit-identical.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "nn/activations.h"
#include "nn/lstm_gates.h"
#include "robustcap/nn/kernel_path.h"

namespace robustcap::nn::detail {
namespace {

TEST(Activations, ExpMatchesLibmToAFewUlp) {
  double worst = 0.0;
  for (float x = -87.0f; x <= 88.0f; x += 0.0137f) {
    const double ref = std::exp(static_cast<double>(x));
    worst = std::max(worst, std::abs(exp_approx(x) - ref) / ref);
  }
  EXPECT_LT(worst, 3e-7);
  EXPECT_EQ(exp_approx(0.0f), 1.0f);
  // Clamped, never inf / nan / denormal: what the gates need for any finite pre-activation.
  EXPECT_TRUE(std::isfinite(exp_approx(1e30f)));
  EXPECT_GT(exp_approx(-1e30f), 0.0f);
}

TEST(Activations, SigmoidAndTanhAbsoluteErrorBelow3e7) {
  double worst_sigmoid = 0.0, worst_tanh = 0.0;
  for (float x = -30.0f; x <= 30.0f; x += 0.00731f) {
    worst_sigmoid = std::max(worst_sigmoid, std::abs(sigmoid(x) - 1.0 / (1.0 + std::exp(-double(x)))));
    worst_tanh = std::max(worst_tanh, std::abs(tanh_approx(x) - std::tanh(double(x))));
  }
  EXPECT_LT(worst_sigmoid, 3e-7);
  EXPECT_LT(worst_tanh, 3e-7);
  EXPECT_EQ(tanh_approx(100.0f), 1.0f);
  EXPECT_EQ(tanh_approx(-100.0f), -1.0f);
  EXPECT_EQ(sigmoid(-200.0f) >= 0.0f, true);
}

TEST(LstmGates, MatchesCellEquationsAndPathsAgreeBitwise) {
  for (int h : {1, 5, 16, 45, 512}) {
    std::mt19937 rng(h);
    std::normal_distribution<float> dist(0.0f, 3.0f);
    std::vector<float> z(4 * h), c0(h);
    for (auto& v : z) v = dist(rng);
    for (auto& v : c0) v = dist(rng);

    std::vector<float> c_portable = c0, h_portable(h);
    lstm_gates(KernelPath::kPortable, z.data(), h, c_portable.data(), h_portable.data());
    for (int j = 0; j < h; ++j) {
      auto sig = [](double x) { return 1.0 / (1.0 + std::exp(-x)); };
      const double c = sig(z[h + j]) * c0[j] + sig(z[j]) * std::tanh(double(z[2 * h + j]));
      ASSERT_NEAR(c_portable[j], c, 1e-6 * (1.0 + std::abs(c))) << h << " " << j;
      ASSERT_NEAR(h_portable[j], sig(z[3 * h + j]) * std::tanh(c), 1e-6) << h << " " << j;
    }
    for (auto path : all_kernel_paths()) {
      if (!kernel_path_supported(path)) continue;
      std::vector<float> c = c0, hh(h);
      lstm_gates(path, z.data(), h, c.data(), hh.data());
      EXPECT_EQ(std::memcmp(c.data(), c_portable.data(), h * sizeof(float)), 0) << to_string(path) << " h=" << h;
      EXPECT_EQ(std::memcmp(hh.data(), h_portable.data(), h * sizeof(float)), 0) << to_string(path) << " h=" << h;
    }
  }
}

}  // namespace
}  // namespace robustcap::nn::detail
