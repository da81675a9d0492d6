#pragma once
// Random weights with the paper's widths and the spec §3.5 names and shapes, for the benchmarks
// that need a full-size checkpoint (PyTorch-like init scale 1/sqrt(fan_in), fixed seed).
#include <cmath>
#include <cstdint>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <vector>

#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/tensor.h"
#include "robustcap/nn/precision.h"

namespace robustcap::bench {

inline constexpr int kPaperWidth[fusion::kNumNets] = {512, 512, 1280, 1024, 512, 512};  // rnn2,3,4,6,7,8

inline io::Tensor random_tensor(std::vector<std::int64_t> shape, float scale, std::mt19937& rng) {
  io::Tensor t;
  t.shape = std::move(shape);
  t.values.resize(static_cast<std::size_t>(t.numel()));
  std::uniform_real_distribution<float> u(-scale, scale);
  for (float& v : t.values) v = u(rng);
  return t;
}

inline io::TensorMap paper_tensors(std::uint32_t seed = 1234) {
  std::mt19937 rng(seed);
  io::TensorMap m;
  for (int i = 0; i < fusion::kNumNets; ++i) {
    const auto n = static_cast<fusion::Net>(i);
    const std::string p(fusion::net_name(n));
    const std::int64_t H = kPaperWidth[i], in = fusion::net_input_size(n), out = fusion::net_output_size(n);
    const float s = 1.0f / std::sqrt(static_cast<float>(H));
    for (int l = 0; l < 2; ++l) {
      const std::string L = std::to_string(l);
      m[p + ".rnn.weight_ih_l" + L] = random_tensor({4 * H, H}, s, rng);
      m[p + ".rnn.weight_hh_l" + L] = random_tensor({4 * H, H}, s, rng);
      m[p + ".rnn.bias_ih_l" + L] = random_tensor({4 * H}, s, rng);
      m[p + ".rnn.bias_hh_l" + L] = random_tensor({4 * H}, s, rng);
    }
    m[p + ".linear1.weight"] = random_tensor({H, in}, 1.0f / std::sqrt(static_cast<float>(in)), rng);
    m[p + ".linear1.bias"] = random_tensor({H}, s, rng);
    m[p + ".linear2.weight"] = random_tensor({out, H}, s, rng);
    m[p + ".linear2.bias"] = random_tensor({out}, s, rng);
    if (n == fusion::Net::kRnn2) {
      m[p + ".init_net.0.weight"] = random_tensor({H, 69}, 0.1f, rng);
      m[p + ".init_net.0.bias"] = random_tensor({H}, 0.1f, rng);
      m[p + ".init_net.2.weight"] = random_tensor({2 * H, H}, s, rng);
      m[p + ".init_net.2.bias"] = random_tensor({2 * H}, s, rng);
      m[p + ".init_net.4.weight"] = random_tensor({4 * H, 2 * H}, s, rng);
      m[p + ".init_net.4.bias"] = random_tensor({4 * H}, s, rng);
    }
  }
  return m;
}

// The paper_tensors() weights, made once per process, and their bf16 and int8 conversions, made
// on first use (thread-safe): what the benchmarks step.
inline const fusion::MethodWeights& paper_weights(nn::Precision precision = nn::Precision::kFp32) {
  static const fusion::MethodWeights fp32 = fusion::MethodWeights::from_tensors(paper_tensors(), "random paper-width weights");
  if (precision == nn::Precision::kFp32) return fp32;
  static std::mutex mutex;
  static std::map<nn::Precision, fusion::MethodWeights> converted;
  const std::lock_guard lock(mutex);
  auto it = converted.find(precision);
  if (it == converted.end()) it = converted.emplace(precision, fp32.with_precision(precision)).first;
  return it->second;
}

}  // namespace robustcap::bench
