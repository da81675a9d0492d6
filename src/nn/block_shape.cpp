#include "robustcap/nn/block_shape.h"

#include <cmath>
#include <random>

#include "robustcap/nn/method_constants.h"

namespace robustcap::nn {

std::vector<NamedBlockShape> paper_block_shapes() {
  using namespace method;  // the fixed input and output widths; the hidden widths are the paper's
  return {
      {"rnn2", {kRnn2Input, 512, kRnn2Output, 2, {kInitNetInput, 512, 1024}}},
      {"rnn3", {kRnn3Input, 512, kRnn3Output, 2, {}}},
      {"rnn4", {kRnn4Input, 1280, kRnn4Output, 2, {}}},
      {"rnn6", {kRnn6Input, 1024, kRnn6Output, 2, {}}},
      {"rnn7", {kRnn7Input, 512, kRnn7Output, 2, {}}},
      {"rnn8", {kRnn8Input, 512, kRnn8Output, 2, {}}},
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
