#pragma once
// What the nn kernel tests share (matvec_test.cpp, precision_test.cpp, recurrent_net_test.cpp):
// the kernel paths this CPU can run, each of which must give the portable path's bits, and
// uniform random inputs.
#include <cstddef>
#include <random>
#include <vector>

#include "robustcap/nn/kernel_path.h"

namespace robustcap::nn::test {

inline std::vector<KernelPath> supported_paths() {
  std::vector<KernelPath> paths;
  for (auto p : all_kernel_paths()) {
    if (kernel_path_supported(p)) paths.push_back(p);
  }
  return paths;
}

// n values uniform in [-bound, bound).
inline std::vector<float> random_vector(std::size_t n, std::mt19937& rng, float bound = 1.0f) {
  std::uniform_real_distribution<float> dist(-bound, bound);
  std::vector<float> v(n);
  for (auto& x : v) x = dist(rng);
  return v;
}

}  // namespace robustcap::nn::test
