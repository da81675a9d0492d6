#pragma once
// Portable random draws: std::uniform_real_distribution and std::normal_distribution differ between
// standard libraries, so synthesis draws its own from the raw 64-bit engine output to keep a seed's
// files identical everywhere.
#include <cmath>
#include <cstdint>
#include <random>

namespace robustcap::synth::detail {

// Uniform in [0, 1) with 53 random bits.
inline double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }
inline double uniform(std::mt19937_64& rng, double lo, double hi) { return lo + (hi - lo) * uniform01(rng); }
// Standard normal by Box-Muller (two engine draws per value; the sine branch is dropped so the draw
// count per value is fixed).
inline double normal01(std::mt19937_64& rng) {
  const double u1 = 1.0 - uniform01(rng);  // (0, 1]: log is finite
  const double u2 = uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}
// Uniform integer in [0, n) (n > 0) by rejection, no modulo bias.
inline std::uint64_t uniform_index(std::mt19937_64& rng, std::uint64_t n) {
  const std::uint64_t limit = UINT64_MAX - UINT64_MAX % n;
  std::uint64_t r;
  do {
    r = rng();
  } while (r >= limit);
  return r % n;
}

inline float logit(float p) { return std::log(p / (1.0f - p)); }
inline float sigmoid(float x) { return 1.0f / (1.0f + std::exp(-x)); }

}  // namespace robustcap::synth::detail
