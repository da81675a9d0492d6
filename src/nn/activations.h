#pragma once
// Branch-free exp, sigmoid and tanh that the compiler vectorises across a gate loop.
//
// std::exp / std::tanh are opaque library calls, one per element: at H = 64 the five per unit
// cost more than the whole matrix-vector product. These use the Cephes expf polynomial
// (relative error about 1e-7) with round-to-nearest by the 1.5 * 2^23 trick and the exponent
// built in the bits, so a loop over them compiles to SIMD code. Results are independent of the
// matvec kernel path (this code is shared), so paths stay bit-identical.
#include <bit>
#include <cstdint>

namespace robustcap::nn::detail {

inline float exp_approx(float x) noexcept {
  // Clamped so 2^n stays a normal float: exp(-87) ~ 1.6e-38, exp(88) ~ 1.65e38.
  x = x < -87.0f ? -87.0f : x;  // value selects, not std::min/max: those keep the loop scalar
  x = x > 88.0f ? 88.0f : x;
  constexpr float kRound = 12582912.0f;  // 1.5 * 2^23: adding it rounds to an integer
  const float n = (x * 1.44269504088896341f + kRound) - kRound;
  // r = x - n ln2 in two parts (Cody-Waite) so r keeps its low bits.
  const float r = (x - n * 0.693359375f) - n * -2.12194440e-4f;
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  const float y = p * (r * r) + r + 1.0f;
  const auto bits = static_cast<std::uint32_t>(static_cast<std::int32_t>(n) + 127) << 23;
  return y * std::bit_cast<float>(bits);
}

inline float sigmoid(float x) noexcept { return 1.0f / (1.0f + exp_approx(-x)); }

// tanh(x) = 2 sigmoid(2x) - 1: absolute error ~1e-7 near 0, exact limits +-1.
inline float tanh_approx(float x) noexcept { return 2.0f / (1.0f + exp_approx(-2.0f * x)) - 1.0f; }

}  // namespace robustcap::nn::detail
