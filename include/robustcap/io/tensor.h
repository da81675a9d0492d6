#pragma once
// Named float tensors: what weight files hold once loaded (safetensors or the authors' .pt).
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace robustcap::io {

// A dense row-major tensor converted to float32 (weights are stored f32; f16/f64 are converted).
struct Tensor {
  std::vector<std::int64_t> shape;
  std::vector<float> values;

  std::int64_t numel() const noexcept {
    std::int64_t n = 1;
    for (auto d : shape) n *= d;
    return n;
  }
  std::string shape_text() const;  // "[2048,512]"
};

// Tensors by name, sorted; the authors' state-dict names ("rnn2.linear1.weight").
using TensorMap = std::map<std::string, Tensor>;

}  // namespace robustcap::io
