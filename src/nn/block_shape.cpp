#include "robustcap/nn/block_shape.h"

#include <cmath>
#include <random>

namespace robustcap::nn {

std::vector<NamedBlockShape> paper_block_shapes() {
  return {
      {"rnn2", {72, 512, 69, 2, {69, 512, 1024}}},
      {"rnn3", {141, 512, 3, 2, {}}},
      {"rnn4", {171, 1280, 69, 2, {}}},
      {"rnn6", {240, 1024, 3, 2, {}}},
      {"rnn7", {141, 512, 144, 2, {}}},
      {"rnn8", {141, 512, 2, 2, {}}},
  };
}

std::int64_t parameter_count(const BlockShape& s) noexcept {
  const std::int64_t h = s.hidden_size;
  std::int64_t n = h * s.input_size + h + s.output_size * h + s.output_size;
  n += static_cast<std::int64_t>(s.num_layers) * (2 * 4 * h * h + 2 * 4 * h);
  if (!s.init_net_widths.empty()) {
    std::vector<std::int64_t> widths(s.init_net_widths.begin(), s.init_net_widths.end());
    widths.push_back(2 * s.num_layers * h);
    for (std::size_t k = 0; k + 1 < widths.size(); ++k) n += widths[k + 1] * widths[k] + widths[k + 1];
  }
  return n;
}

io::TensorMap random_block_tensors(const BlockShape& s, std::string_view prefix, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  io::TensorMap tensors;
  const std::string head = prefix.empty() ? std::string() : std::string(prefix) + ".";
  auto add = [&](const std::string& name, std::vector<std::int64_t> shape, double bound) {
    io::Tensor t;
    t.shape = std::move(shape);
    t.values.resize(static_cast<std::size_t>(t.numel()));
    std::uniform_real_distribution<float> dist(static_cast<float>(-bound), static_cast<float>(bound));
    for (auto& v : t.values) v = dist(rng);
    tensors[head + name] = std::move(t);
  };
  const std::int64_t h = s.hidden_size;
  const double lstm_bound = 1.0 / std::sqrt(static_cast<double>(h));
  add("linear1.weight", {h, s.input_size}, 1.0 / std::sqrt(static_cast<double>(s.input_size)));
  add("linear1.bias", {h}, 1.0 / std::sqrt(static_cast<double>(s.input_size)));
  for (int l = 0; l < s.num_layers; ++l) {
    const std::string k = std::to_string(l);
    add("rnn.weight_ih_l" + k, {4 * h, h}, lstm_bound);
    add("rnn.weight_hh_l" + k, {4 * h, h}, lstm_bound);
    add("rnn.bias_ih_l" + k, {4 * h}, lstm_bound);
    add("rnn.bias_hh_l" + k, {4 * h}, lstm_bound);
  }
  add("linear2.weight", {s.output_size, h}, lstm_bound);
  add("linear2.bias", {s.output_size}, lstm_bound);
  if (!s.init_net_widths.empty()) {
    std::vector<std::int64_t> widths(s.init_net_widths.begin(), s.init_net_widths.end());
    widths.push_back(2 * s.num_layers * h);
    for (std::size_t k = 0; k + 1 < widths.size(); ++k) {
      const std::string base = "init_net." + std::to_string(2 * k);
      const double bound = 1.0 / std::sqrt(static_cast<double>(widths[k]));
      add(base + ".weight", {widths[k + 1], widths[k]}, bound);
      add(base + ".bias", {widths[k + 1]}, bound);
    }
  }
  return tensors;
}

}  // namespace robustcap::nn
