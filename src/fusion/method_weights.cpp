#include "robustcap/fusion/method_weights.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <charconv>
#include <cmath>
#include <exception>
#include <optional>
#include <set>
#include <system_error>
#include <thread>
#include <vector>

#include "robustcap/base/error.h"
#include "robustcap/base/method_rates.h"
#include "robustcap/io/safetensors.h"
#include "robustcap/io/torch_checkpoint.h"
#include "robustcap/nn/method_constants.h"

namespace robustcap::fusion {
namespace {

constexpr std::array<Net, kNumNets> kNets = {Net::kRnn2, Net::kRnn3, Net::kRnn4, Net::kRnn6, Net::kRnn7, Net::kRnn8};
// Spec §3.2: init_net maps the 69 joint coordinates to the (h, c) of both layers.
using nn::method::kInitNetInput;

struct ExpectedTensor {
  std::string name;
  std::vector<std::int64_t> shape;
};

// The §3.5 tensor list of one net of width H.
std::vector<ExpectedTensor> expected_tensors(Net n, std::int64_t H) {
  const std::string p = std::string(net_name(n)) + ".";
  std::vector<ExpectedTensor> e;
  for (int l = 0; l < 2; ++l) {
    const std::string s = std::to_string(l);
    e.push_back({p + "rnn.weight_ih_l" + s, {4 * H, H}});
    e.push_back({p + "rnn.weight_hh_l" + s, {4 * H, H}});
    e.push_back({p + "rnn.bias_ih_l" + s, {4 * H}});
    e.push_back({p + "rnn.bias_hh_l" + s, {4 * H}});
  }
  e.push_back({p + "linear1.weight", {H, net_input_size(n)}});
  e.push_back({p + "linear1.bias", {H}});
  e.push_back({p + "linear2.weight", {net_output_size(n), H}});
  e.push_back({p + "linear2.bias", {net_output_size(n)}});
  if (n == Net::kRnn2) {
    e.push_back({p + "init_net.0.weight", {H, kInitNetInput}});
    e.push_back({p + "init_net.0.bias", {H}});
    e.push_back({p + "init_net.2.weight", {2 * H, H}});
    e.push_back({p + "init_net.2.bias", {2 * H}});
    e.push_back({p + "init_net.4.weight", {4 * H, 2 * H}});
    e.push_back({p + "init_net.4.bias", {4 * H}});
  }
  return e;
}

// The width of net n: columns of rnn.weight_hh_l0, else rows of linear1.weight; -1 if neither.
template <typename Map>
std::int64_t width_of(const Map& tensors, Net n) {
  const std::string p(net_name(n));
  if (auto it = tensors.find(p + ".rnn.weight_hh_l0"); it != tensors.end() && it->second.shape.size() == 2)
    return it->second.shape[1];
  if (auto it = tensors.find(p + ".linear1.weight"); it != tensors.end() && it->second.shape.size() == 2)
    return it->second.shape[0];
  return -1;
}

}  // namespace

std::string_view net_name(Net n) noexcept {
  switch (n) {
    case Net::kRnn2: return "rnn2";
    case Net::kRnn3: return "rnn3";
    case Net::kRnn4: return "rnn4";
    case Net::kRnn6: return "rnn6";
    case Net::kRnn7: return "rnn7";
    case Net::kRnn8: return "rnn8";
  }
  return "?";
}

int net_input_size(Net n) noexcept {
  switch (n) {
    case Net::kRnn2: return nn::method::kRnn2Input;  // a^r (18), o^r (54)
    case Net::kRnn3: return nn::method::kRnn3Input;  // a^r, o^r, rnn2 joints (69)
    case Net::kRnn4: return nn::method::kRnn4Input;  // a^c, o^c, normalised landmarks (99)
    case Net::kRnn6: return nn::method::kRnn6Input;  // a^c, o^c, raw landmarks (99), rnn4 joints (69)
    case Net::kRnn7: return nn::method::kRnn7Input;  // a^r, o^r, fused joints
    case Net::kRnn8: return nn::method::kRnn8Input;
  }
  return 0;
}

int net_output_size(Net n) noexcept {
  switch (n) {
    case Net::kRnn2: return nn::method::kRnn2Output;  // joints 1..23, root frame
    case Net::kRnn3: return nn::method::kRnn3Output;  // root velocity / 3, root frame
    case Net::kRnn4: return nn::method::kRnn4Output;  // joints 1..23, camera frame
    case Net::kRnn6: return nn::method::kRnn6Output;  // root position, camera frame
    case Net::kRnn7: return nn::method::kRnn7Output;  // 24 x 6D
    case Net::kRnn8: return nn::method::kRnn8Output;  // contact logits
  }
  return 0;
}

struct MethodWeights::Impl {
  std::string source;
  std::vector<nn::RecurrentNet> nets;
  nn::Precision stored = nn::Precision::kFp32;
};

namespace {

// Spec §3.5 problems of a name -> tensor (or view) map: names and shapes only.
template <typename Map>
std::string check_names_and_shapes(const Map& tensors) {
  std::string problems;
  auto add = [&](const std::string& line) {
    if (!problems.empty()) problems += "; ";
    problems += line;
  };
  std::set<std::string> known;
  for (Net n : kNets) {
    const std::int64_t H = width_of(tensors, n);
    if (H <= 0) {
      add(std::string(net_name(n)) + ": width unknown (no " + std::string(net_name(n)) +
          ".rnn.weight_hh_l0 or .linear1.weight of rank 2)");
    }
    for (const auto& e : expected_tensors(n, H)) {
      known.insert(e.name);
      auto it = tensors.find(e.name);
      if (it == tensors.end()) {
        add("missing " + e.name);
      } else if (H > 0 && it->second.shape != e.shape) {
        add(e.name + " is " + it->second.shape_text() + ", expected " + shape_string(e.shape) + " (H=" +
            std::to_string(H) + ")");
      }
    }
  }
  for (const auto& [name, tensor] : tensors) {
    if (!known.count(name)) add("unexpected tensor " + name + " " + tensor.shape_text());
  }
  return problems;
}

// Builds the six nets, on up to `threads` threads (the nets are independent; each packs its own
// tensors). The largest nets go first so the threads finish together. An error of a net is
// rethrown after all threads end, the first net's in kNets order, as a sequential build would.
std::vector<nn::RecurrentNet> build_nets(const io::TensorViewMap& tensors, std::string_view source, unsigned threads) {
  std::array<std::optional<nn::RecurrentNet>, kNumNets> nets;
  std::array<std::exception_ptr, kNumNets> errors;
  std::array<int, kNumNets> order{};
  std::array<std::int64_t, kNumNets> size{};
  for (int i = 0; i < kNumNets; ++i) {
    order[i] = i;
    const std::int64_t H = width_of(tensors, kNets[i]);
    size[i] = H * H;
  }
  std::stable_sort(order.begin(), order.end(), [&size](int a, int b) { return size[a] > size[b]; });
  std::atomic<int> next{0};
  auto work = [&]() {
    for (int k; (k = next.fetch_add(1)) < kNumNets;) {
      const int i = order[k];
      try {
        nets[i] = nn::RecurrentNet::from_tensors(tensors, net_name(kNets[i]));
      } catch (const Error& e) {
        // The net's message names the net and tensor; the file comes first, as in every load error.
        errors[i] = std::make_exception_ptr(Error(e.kind(), std::string(source) + ": " + e.what()));
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  std::vector<std::thread> helpers;
  for (unsigned t = 1; t < std::min<unsigned>(threads, kNumNets); ++t) helpers.emplace_back(work);
  work();
  for (auto& t : helpers) t.join();
  for (const auto& e : errors) {
    if (e) std::rethrow_exception(e);
  }
  std::vector<nn::RecurrentNet> out;
  out.reserve(kNumNets);
  for (auto& n : nets) out.push_back(std::move(*n));
  return out;
}

}  // namespace

std::string MethodWeights::check(const io::TensorMap& tensors) { return check_names_and_shapes(tensors); }

MethodWeights MethodWeights::from_tensors(const io::TensorMap& tensors, std::string_view source) {
  return from_tensors(io::view_tensors(tensors), source);
}

MethodWeights MethodWeights::from_tensors(const io::TensorViewMap& tensors, std::string_view source) {
  const std::string problems = check_names_and_shapes(tensors);
  if (!problems.empty()) {
    throw Error(ErrorKind::kShape,
                std::string(source) + ": not the method's six networks (spec 3.5): " + problems);
  }
  auto impl = std::make_shared<Impl>();
  impl->source = std::string(source);
  impl->nets = build_nets(tensors, source, std::max(1u, std::thread::hardware_concurrency()));
  MethodWeights w;
  w.impl_ = std::move(impl);
  return w;
}

namespace {

// Shortest decimal text that reads back as `value` ("60", "3").
std::string decimal_text(double value) {
  std::array<char, 32> buffer{};
  const auto [end, ec] = std::to_chars(buffer.data(), buffer.data() + buffer.size(), value);
  return ec == std::errc{} ? std::string(buffer.data(), end) : std::to_string(value);
}

void check_entry(const std::map<std::string, std::string>& metadata, std::string_view key, double expected,
                 std::string_view what, std::string_view source) {
  const auto it = metadata.find(std::string(key));
  if (it == metadata.end()) return;
  const std::string& text = it->second;
  double found = 0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), found);
  const std::string where = std::string(source) + ": metadata " + std::string(key) + " is '" + text + "'";
  if (ec != std::errc{} || end != text.data() + text.size() || !std::isfinite(found))
    throw Error(ErrorKind::kValue, where + ", expected a number (" + decimal_text(expected) + ")");
  if (found != expected)
    throw Error(ErrorKind::kValue, where + ", expected " + decimal_text(expected) + " (the runtime's " +
                                       std::string(what) + "): weights trained for another " + std::string(what) +
                                       " do not fit this build");
}

}  // namespace

std::map<std::string, std::string> method_metadata() {
  return {{std::string(kFpsMetadataKey), decimal_text(method::kNetworkFps)},
          {std::string(kVelocityScaleMetadataKey), decimal_text(method::kVelocityScale)}};
}

void check_method_metadata(const std::map<std::string, std::string>& metadata, std::string_view source) {
  check_entry(metadata, kFpsMetadataKey, method::kNetworkFps, "frame rate", source);
  check_entry(metadata, kVelocityScaleMetadataKey, method::kVelocityScale, "velocity scale", source);
}

MethodWeights MethodWeights::load(const std::filesystem::path& path) {
  const std::string ext = path.extension().string();
  // The authors' checkpoint carries no metadata: it is the paper's 60 fps and velocity scale 3.
  // Both formats are read in place (mapped) and packed from there, so the weights are copied once.
  if (ext == ".pt" || ext == ".pth") return from_tensors(io::map_torch_state_dict(path).tensors, path.string());
  if (ext == ".safetensors") {
    const io::MappedTensors file = io::map_safetensors(path);
    check_method_metadata(file.metadata, path.string());
    nn::Precision stored = nn::Precision::kFp32;
    if (const auto it = file.metadata.find(std::string(kPrecisionMetadataKey)); it != file.metadata.end()) {
      const std::optional<nn::Precision> p = nn::parse_precision(it->second);
      if (!p || *p == nn::Precision::kInt8)
        throw Error(ErrorKind::kValue, path.string() + ": metadata " + std::string(kPrecisionMetadataKey) + " is '" +
                                           it->second + "', expected fp32 or bf16");
      stored = *p;
    }
    MethodWeights w = from_tensors(file.tensors, path.string());
    auto impl = std::make_shared<Impl>(*w.impl_);  // the nets are shared, not copied
    impl->stored = stored;
    w.impl_ = std::move(impl);
    return w;
  }
  throw Error(ErrorKind::kUnsupported,
              path.string() + ": expected a weights file ending in .pt, .pth or .safetensors, got '" + ext + "'");
}

MethodWeights MethodWeights::with_precision(nn::Precision precision) const {
  auto impl = std::make_shared<Impl>();
  impl->source = impl_->source;
  impl->nets.reserve(kNumNets);
  for (const nn::RecurrentNet& n : impl_->nets) impl->nets.push_back(n.with_precision(precision));
  impl->stored = impl_->stored;
  MethodWeights w;
  w.impl_ = std::move(impl);
  return w;
}

nn::Precision MethodWeights::precision() const noexcept { return impl_->nets.front().precision(); }

nn::Precision MethodWeights::stored_precision() const noexcept { return impl_->stored; }

const nn::RecurrentNet& MethodWeights::net(Net n) const noexcept { return impl_->nets[index(n)]; }

std::int64_t MethodWeights::parameter_count() const noexcept {
  std::int64_t total = 0;
  for (const auto& n : impl_->nets) total += n.parameter_count();
  return total;
}

std::int64_t MethodWeights::step_bytes() const noexcept {
  std::int64_t total = 0;
  for (const auto& n : impl_->nets) total += n.step_bytes();
  return total;
}

const std::string& MethodWeights::source() const noexcept { return impl_->source; }

}  // namespace robustcap::fusion
