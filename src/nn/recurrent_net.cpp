#include "robustcap/nn/recurrent_net.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <optional>
#include <set>

#include "nn/lstm_gates.h"
#include "nn/matvec.h"
#include "nn/recurrent_net_impl.h"
#include "robustcap/base/error.h"

namespace robustcap::nn {

using detail::kLanes;
using detail::LinearLayer;
using detail::LstmLayer;
using detail::PackedBf16Matrix;
using detail::PackedInt8Matrix;
using detail::PackedMatrix;
using detail::round_up;

namespace {

constexpr int kMethodLayers = 2;  // the method's LSTM depth, assumed only to list missing tensors

// ---------------------------------------------------------------------------------------------
// Loading: every expected tensor with its expected shape (-1 = any positive size), checked in one
// pass so the error lists all problems at once.

struct Expected {
  std::string name;  // without the prefix
  std::vector<std::int64_t> shape;
};

class TensorChecker {
 public:
  TensorChecker(const io::TensorViewMap& tensors, std::string_view prefix)
      : tensors_(tensors), prefix_(prefix.empty() ? std::string() : std::string(prefix) + ".") {}

  std::string key(const std::string& name) const { return prefix_ + name; }

  const io::TensorView* find(const std::string& name) const {
    auto it = tensors_.find(key(name));
    return it == tensors_.end() ? nullptr : &it->second;
  }
  // Dimension `axis` of a tensor of rank `rank`, or -1 if absent or of another rank.
  std::int64_t dim(const std::string& name, std::size_t rank, std::size_t axis) const {
    const io::TensorView* t = find(name);
    if (t == nullptr || t->shape.size() != rank || t->shape[axis] <= 0) return -1;
    return t->shape[axis];
  }

  // Names (without prefix) of all tensors under the prefix.
  std::vector<std::string> names_under_prefix() const {
    std::vector<std::string> names;
    for (const auto& [k, v] : tensors_) {
      if (k.size() > prefix_.size() && k.compare(0, prefix_.size(), prefix_) == 0) names.push_back(k.substr(prefix_.size()));
    }
    return names;
  }

  // Checks one expected tensor's name and shape; returns it if usable. The values are checked
  // (finite) by the packing pass, which reads them anyway.
  const io::TensorView* check(const Expected& e) {
    expected_.insert(e.name);
    const io::TensorView* t = find(e.name);
    const std::string want = shape_string(e.shape);
    if (t == nullptr) {
      missing_ = true;
      problems_.push_back("missing " + key(e.name) + " (expected " + want + ")");
      return nullptr;
    }
    bool ok = t->shape.size() == e.shape.size();
    for (std::size_t i = 0; ok && i < e.shape.size(); ++i) {
      ok = t->shape[i] > 0 && (e.shape[i] < 0 || t->shape[i] == e.shape[i]);
    }
    if (!ok) {
      problems_.push_back(key(e.name) + " is " + shape_string(t->shape) + ", expected " + want);
      return nullptr;
    }
    const std::size_t held = t->bytes.size() / io::element_size(t->dtype);
    if (static_cast<std::int64_t>(held) != t->numel() || t->bytes.size() % io::element_size(t->dtype) != 0) {
      problems_.push_back(key(e.name) + " holds " + std::to_string(held) + " values, expected " +
                          std::to_string(t->numel()) + " for shape " + shape_string(t->shape));
      return nullptr;
    }
    accepted_.emplace_back(t, key(e.name));
    parameters_ += t->numel();
    return t;
  }

  // After the names and shapes: throws listing every problem (non-finite values of the tensors
  // accepted so far included, found here on this error path only).
  void finish(std::string_view prefix) {
    for (const auto& name : names_under_prefix()) {
      if (!expected_.count(name)) {
        const io::TensorView& t = tensors_.at(key(name));
        problems_.push_back("unexpected tensor " + key(name) + " " + shape_string(t.shape));
      }
    }
    if (problems_.empty()) return;
    for (const auto& [t, name] : accepted_) add_if_non_finite(*t);
    throw_problems(prefix);
  }

  // The packing found a non-finite value in `t` (a tensor check() accepted).
  void add_if_non_finite(const io::TensorView& t) {
    const std::vector<float> values = t.to_f32();
    for (std::size_t i = 0; i < values.size(); ++i) {
      if (!std::isfinite(values[i])) {
        problems_.push_back(name_of(t) + " has a non-finite value at flat index " + std::to_string(i) +
                            ", expected finite weights");
        return;
      }
    }
  }
  void throw_problems(std::string_view prefix) const {
    if (problems_.empty()) return;
    std::string message = std::string(prefix.empty() ? "recurrent net" : prefix) + ": " +
                          std::to_string(problems_.size()) + (problems_.size() == 1 ? " problem" : " problems") +
                          " with the tensors: ";
    for (std::size_t i = 0; i < problems_.size(); ++i) message += (i ? "; " : "") + problems_[i];
    throw Error(missing_ ? ErrorKind::kMissing : ErrorKind::kShape, message);
  }

  std::int64_t parameters() const noexcept { return parameters_; }

 private:
  std::string name_of(const io::TensorView& t) const {
    for (const auto& [view, name] : accepted_) {
      if (view == &t) return name;
    }
    return "?";
  }

  const io::TensorViewMap& tensors_;
  std::string prefix_;
  std::set<std::string> expected_;
  std::vector<std::pair<const io::TensorView*, std::string>> accepted_;
  std::vector<std::string> problems_;
  bool missing_ = false;
  std::int64_t parameters_ = 0;
};

// "rnn.weight_ih_l3" -> 3; "init_net.4.weight" -> 4 (with the given head and tail).
std::optional<int> parse_index(const std::string& name, std::string_view head, std::string_view tail) {
  if (name.size() <= head.size() + tail.size() || name.compare(0, head.size(), head) != 0 ||
      name.compare(name.size() - tail.size(), tail.size(), tail) != 0) {
    return std::nullopt;
  }
  const std::string digits = name.substr(head.size(), name.size() - head.size() - tail.size());
  if (digits.empty() || digits.size() > 4 || !std::all_of(digits.begin(), digits.end(), ::isdigit)) return std::nullopt;
  return std::stoi(digits);
}

// Packs a [rows, cols] weight into columns [col_offset, col_offset + cols) of `m` straight from
// where it lies (a mapped file: one pass, no copy in between), then releases its bytes. Notes a
// non-finite value in `check`.
void pack_columns(PackedMatrix& m, const io::TensorView& weight, int col_offset, TensorChecker& check) {
  const int cols = static_cast<int>(weight.shape[1]);
  bool finite = true;
  if (weight.is_host_f32()) {
    finite = m.set_columns_from_bytes(weight.bytes.data(), cols, col_offset);
  } else {
    const std::vector<float> values = weight.to_f32();
    finite = m.set_columns(values.data(), cols, col_offset);
  }
  if (!finite) check.add_if_non_finite(weight);
  weight.release();
}

std::vector<float> bias_values(const io::TensorView& bias, TensorChecker& check) {
  std::vector<float> values = bias.to_f32();
  if (!std::all_of(values.begin(), values.end(), [](float v) { return std::isfinite(v); })) check.add_if_non_finite(bias);
  bias.release();
  return values;
}

LinearLayer make_linear(const io::TensorView& weight, const io::TensorView& bias, TensorChecker& check) {
  LinearLayer layer;
  layer.out = static_cast<int>(weight.shape[0]);
  layer.in = static_cast<int>(weight.shape[1]);
  layer.weight = PackedMatrix(layer.out, round_up(layer.in, kLanes));
  pack_columns(layer.weight, weight, 0, check);
  layer.bias = bias_values(bias, check);
  return layer;
}

std::int64_t bias_bytes(const std::vector<float>& bias) { return static_cast<std::int64_t>(bias.size() * sizeof(float)); }

// The bytes one product streams: the weights of the net's precision and the bias.
std::int64_t product_bytes(Precision precision, const PackedMatrix& f32, const PackedBf16Matrix& bf16,
                           const PackedInt8Matrix& int8, const std::vector<float>& bias) {
  switch (precision) {
    case Precision::kBf16:
      return bf16.bytes() + bias_bytes(bias);
    case Precision::kInt8:
      return int8.bytes() + bias_bytes(bias);
    case Precision::kFp32:
      break;
  }
  return f32.bytes() + bias_bytes(bias);
}

std::int64_t step_bytes_of(const RecurrentNet::Impl& m) {
  auto linear = [](const LinearLayer& l) {
    return product_bytes(l.precision, l.weight, l.weight_bf16, l.weight_int8, l.bias);
  };
  std::int64_t bytes = linear(m.linear1) + linear(m.linear2);
  for (const auto& layer : m.lstm) {
    bytes += product_bytes(m.precision, layer.fused, layer.fused_bf16, layer.fused_int8, layer.bias);
  }
  return bytes;
}

// ---------------------------------------------------------------------------------------------
// Per-step math.

inline void relu_in_place(float* v, int n) noexcept {
  for (int i = 0; i < n; ++i) v[i] = std::max(v[i], 0.0f);
}

[[noreturn]] void precondition_failed(const char* what) noexcept {
  std::fprintf(stderr, "robustcap::nn: precondition violated: %s\n", what);
  std::abort();
}

// y = W x + b with the weights of the net's precision; xq is the state's int8 scratch (int8 only).
void product(Precision precision, const PackedMatrix& f32, const PackedBf16Matrix& bf16, const PackedInt8Matrix& int8,
             const float* x, const float* bias, std::int8_t* xq, float* y) noexcept {
  switch (precision) {
    case Precision::kFp32:
      detail::matvec(f32, x, bias, y);
      return;
    case Precision::kBf16:
      detail::matvec(bf16, x, bias, y);
      return;
    case Precision::kInt8:
      detail::matvec(int8, x, bias, xq, y);
      return;
  }
}

void product_batch(Precision precision, const PackedMatrix& f32, const PackedBf16Matrix& bf16,
                   const PackedInt8Matrix& int8, const float* const* xs, int count, const float* bias,
                   std::int8_t* const* xqs, float* const* ys) noexcept {
  switch (precision) {
    case Precision::kFp32:
      detail::matvec_batch(f32, xs, count, bias, ys);
      return;
    case Precision::kBf16:
      detail::matvec_batch(bf16, xs, count, bias, ys);
      return;
    case Precision::kInt8:
      detail::matvec_batch(int8, xs, count, bias, xqs, ys);
      return;
  }
}

void linear(const RecurrentNet::Impl&, const LinearLayer& l, const float* x, std::int8_t* xq, float* y) noexcept {
  product(l.precision, l.weight, l.weight_bf16, l.weight_int8, x, l.bias.data(), xq, y);
}
void lstm_product(const RecurrentNet::Impl& m, const LstmLayer& l, const float* xh, std::int8_t* xq, float* z) noexcept {
  product(m.precision, l.fused, l.fused_bf16, l.fused_int8, xh, l.bias.data(), xq, z);
}
void linear_batch(const RecurrentNet::Impl&, const LinearLayer& l, const float* const* xs, int count,
                  std::int8_t* const* xqs, float* const* ys) noexcept {
  product_batch(l.precision, l.weight, l.weight_bf16, l.weight_int8, xs, count, l.bias.data(), xqs, ys);
}
void lstm_product_batch(const RecurrentNet::Impl& m, const LstmLayer& l, const float* const* xs, int count,
                        std::int8_t* const* xqs, float* const* ys) noexcept {
  product_batch(m.precision, l.fused, l.fused_bf16, l.fused_int8, xs, count, l.bias.data(), xqs, ys);
}

// The state's int8 scratch (only int8 nets use it; char-typed access to float storage is allowed).
std::int8_t* quantised_scratch(const RecurrentNet::Impl& m, RecurrentState& state) noexcept {
  return reinterpret_cast<std::int8_t*>(state.buffer() + m.layout.quantised);
}

}  // namespace

RecurrentNet RecurrentNet::from_tensors(const io::TensorMap& tensors, std::string_view prefix) {
  return from_tensors(io::view_tensors(tensors), prefix);
}

RecurrentNet RecurrentNet::from_tensors(const io::TensorViewMap& tensors, std::string_view prefix) {
  TensorChecker check(tensors, prefix);
  const auto names = check.names_under_prefix();

  // Number of LSTM layers: one past the highest "_l<k>" index present.
  int layers = 0;
  for (const auto& name : names) {
    for (const char* tail : {"weight_ih_l", "weight_hh_l", "bias_ih_l", "bias_hh_l"}) {
      if (auto k = parse_index(name + "#", std::string("rnn.") + tail, "#")) layers = std::max(layers, *k + 1);
    }
  }
  if (layers == 0) layers = kMethodLayers;

  // Widths, each from the first tensor that has it.
  std::int64_t hidden = check.dim("rnn.weight_hh_l0", 2, 1);
  if (hidden < 0) hidden = check.dim("linear1.weight", 2, 0);
  if (hidden < 0) hidden = check.dim("linear2.weight", 2, 1);
  const std::int64_t input = check.dim("linear1.weight", 2, 1);
  const std::int64_t output = check.dim("linear2.weight", 2, 0);
  const std::int64_t gates = hidden < 0 ? -1 : 4 * hidden;

  auto impl = std::make_shared<Impl>();
  const io::TensorView* l1w = check.check({"linear1.weight", {hidden, input}});
  const io::TensorView* l1b = check.check({"linear1.bias", {hidden}});
  struct LstmTensors {
    const io::TensorView *w_ih, *w_hh, *b_ih, *b_hh;
  };
  std::vector<LstmTensors> lstm_tensors;
  for (int l = 0; l < layers; ++l) {
    const std::string k = std::to_string(l);
    lstm_tensors.push_back({check.check({"rnn.weight_ih_l" + k, {gates, hidden}}),
                            check.check({"rnn.weight_hh_l" + k, {gates, hidden}}),
                            check.check({"rnn.bias_ih_l" + k, {gates}}), check.check({"rnn.bias_hh_l" + k, {gates}})});
  }
  const io::TensorView* l2w = check.check({"linear2.weight", {output, hidden}});
  const io::TensorView* l2b = check.check({"linear2.bias", {output}});

  // init_net: Linear layers at the even indices 0, 2, ..., the last one 2 * layers * H wide.
  int init_last = -1;
  for (const auto& name : names) {
    for (const char* tail : {".weight", ".bias"}) {
      if (auto k = parse_index(name, "init_net.", tail); k && *k % 2 == 0) init_last = std::max(init_last, *k);
    }
  }
  std::vector<std::pair<const io::TensorView*, const io::TensorView*>> init_tensors;
  std::int64_t init_in = -1;
  for (int k = 0; k <= init_last; k += 2) {
    const std::string base = "init_net." + std::to_string(k);
    const std::int64_t out = k == init_last ? (hidden < 0 ? -1 : 2 * layers * hidden) : check.dim(base + ".weight", 2, 0);
    const io::TensorView* w = check.check({base + ".weight", {out, init_in}});
    const io::TensorView* b = check.check({base + ".bias", {out}});
    init_tensors.emplace_back(w, b);
    init_in = w ? w->shape[0] : out;
  }
  check.finish(prefix);

  // All tensors present and consistent: pack.
  impl->input_size = static_cast<int>(input);
  impl->hidden_size = static_cast<int>(hidden);
  impl->output_size = static_cast<int>(output);
  impl->linear1 = make_linear(*l1w, *l1b, check);
  impl->linear2 = make_linear(*l2w, *l2b, check);
  const int h = impl->hidden_size;
  for (const auto& t : lstm_tensors) {
    LstmLayer layer;
    layer.in = static_cast<int>(t.w_ih->shape[1]);
    layer.h_column = round_up(layer.in, kLanes);
    layer.fused = PackedMatrix(4 * h, layer.h_column + round_up(h, kLanes));
    pack_columns(layer.fused, *t.w_ih, 0, check);
    pack_columns(layer.fused, *t.w_hh, layer.h_column, check);
    layer.bias = bias_values(*t.b_ih, check);
    const std::vector<float> b_hh = bias_values(*t.b_hh, check);
    for (std::size_t i = 0; i < layer.bias.size(); ++i) layer.bias[i] += b_hh[i];
    impl->lstm.push_back(std::move(layer));
  }
  for (const auto& [w, b] : init_tensors) impl->init_net.push_back(make_linear(*w, *b, check));
  check.throw_problems(prefix);

  impl->parameter_count = check.parameters();
  impl->step_bytes = step_bytes_of(*impl);

  // The per-stream buffer layout.
  auto& layout = impl->layout;
  std::size_t cursor = 0;
  auto region = [&cursor](int floats) {
    const std::size_t at = cursor;
    cursor += static_cast<std::size_t>(round_up(std::max(floats, 1), kLanes));
    return at;
  };
  layout.input = region(impl->input_size);
  for (const auto& layer : impl->lstm) {
    layout.xh.push_back(region(layer.fused.padded_cols()));
    layout.c.push_back(region(h));
  }
  layout.gates = region(4 * h);
  if (!impl->init_net.empty()) {
    layout.init_input = region(impl->init_net.front().in);
    for (const auto& layer : impl->init_net) layout.init.push_back(region(layer.out));
  }
  layout.total = cursor;
  return RecurrentNet(std::move(impl));
}

int RecurrentNet::input_size() const noexcept { return impl_->input_size; }
int RecurrentNet::hidden_size() const noexcept { return impl_->hidden_size; }
int RecurrentNet::output_size() const noexcept { return impl_->output_size; }
int RecurrentNet::num_layers() const noexcept { return static_cast<int>(impl_->lstm.size()); }
bool RecurrentNet::has_init_net() const noexcept { return !impl_->init_net.empty(); }
int RecurrentNet::init_input_size() const noexcept { return impl_->init_net.empty() ? 0 : impl_->init_net.front().in; }
std::int64_t RecurrentNet::parameter_count() const noexcept { return impl_->parameter_count; }
std::int64_t RecurrentNet::step_bytes() const noexcept { return impl_->step_bytes; }
Precision RecurrentNet::precision() const noexcept { return impl_->precision; }

RecurrentNet RecurrentNet::with_precision(Precision precision) const {
  const Impl& m = *impl_;
  if (precision == m.precision) return *this;
  if (m.precision != Precision::kFp32) {
    throw Error(ErrorKind::kUnsupported, "recurrent net: with_precision(" + std::string(to_string(precision)) +
                                             ") on a " + std::string(to_string(m.precision)) +
                                             " net: expected an fp32 net (convert the loaded weights, not a copy "
                                             "already rounded)");
  }
  auto q = std::make_shared<Impl>();
  q->precision = precision;
  q->input_size = m.input_size;
  q->hidden_size = m.hidden_size;
  q->output_size = m.output_size;
  q->parameter_count = m.parameter_count;
  // Each product's weights in the new precision; the fp32 copy is left out (memory).
  // linear1 and linear2 in bf16 for bf16 and int8 nets alike (LinearLayer::precision).
  auto convert_linear = [](const LinearLayer& l) {
    LinearLayer out;
    out.precision = Precision::kBf16;
    out.in = l.in;
    out.out = l.out;
    out.bias = l.bias;
    out.weight_bf16 = PackedBf16Matrix(l.weight);
    return out;
  };
  q->linear1 = convert_linear(m.linear1);
  q->linear2 = convert_linear(m.linear2);
  for (const auto& layer : m.lstm) {
    LstmLayer out;
    out.in = layer.in;
    out.h_column = layer.h_column;
    out.bias = layer.bias;
    if (precision == Precision::kBf16) {
      out.fused_bf16 = PackedBf16Matrix(layer.fused);
    } else {
      // x and h have different ranges: each part of a row gets its own scale.
      const detail::Int8Group groups[] = {{0, layer.in, 0}, {layer.h_column, m.hidden_size, 0}};
      out.fused_int8 = PackedInt8Matrix(layer.fused, groups);
    }
    q->lstm.push_back(std::move(out));
  }
  for (const auto& layer : m.init_net) {
    LinearLayer copy;
    copy.weight = layer.weight;
    copy.bias = layer.bias;
    copy.in = layer.in;
    copy.out = layer.out;
    q->init_net.push_back(std::move(copy));
  }
  q->step_bytes = step_bytes_of(*q);
  q->layout = m.layout;
  if (precision == Precision::kInt8) {
    // One scratch for every int8 product of a step (they run one after another).
    std::size_t widest = std::max(q->linear1.weight_int8.scratch_bytes(), q->linear2.weight_int8.scratch_bytes());
    for (const auto& layer : q->lstm) widest = std::max(widest, layer.fused_int8.scratch_bytes());
    q->layout.quantised = q->layout.total;
    q->layout.total += (widest + 63) / 64 * (64 / sizeof(float));
  }
  return RecurrentNet(std::move(q));
}

RecurrentState::RecurrentState(const RecurrentNet& net) : net_(net.impl_), buffer_(net_->layout.total, 0.0f) {}

void RecurrentState::reset() noexcept { std::fill(buffer_.begin(), buffer_.end(), 0.0f); }

std::span<const float> RecurrentState::h(int layer) const noexcept {
  return {buffer_.data() + net_->layout.xh[layer] + net_->lstm[layer].h_column, static_cast<std::size_t>(net_->hidden_size)};
}
std::span<const float> RecurrentState::c(int layer) const noexcept {
  return {buffer_.data() + net_->layout.c[layer], static_cast<std::size_t>(net_->hidden_size)};
}
std::span<float> RecurrentState::h(int layer) noexcept {
  return {buffer_.data() + net_->layout.xh[layer] + net_->lstm[layer].h_column, static_cast<std::size_t>(net_->hidden_size)};
}
std::span<float> RecurrentState::c(int layer) noexcept {
  return {buffer_.data() + net_->layout.c[layer], static_cast<std::size_t>(net_->hidden_size)};
}

void step(const RecurrentNet& net, RecurrentState& state, std::span<const float> in, std::span<float> out) {
  const RecurrentNet::Impl& m = net.impl();
  if (&state.net() != &m) precondition_failed("step: the state was made for another net");
  if (static_cast<int>(in.size()) != m.input_size) precondition_failed("step: in.size() != input_size()");
  if (static_cast<int>(out.size()) != m.output_size) precondition_failed("step: out.size() != output_size()");

  float* buffer = state.buffer();
  const auto& layout = m.layout;
  const int h = m.hidden_size;

  std::int8_t* xq = quantised_scratch(m, state);
  float* input = buffer + layout.input;
  std::copy(in.begin(), in.end(), input);
  // linear1 + ReLU straight into layer 0's x slot.
  float* x0 = buffer + layout.xh[0];
  linear(m, m.linear1, input, xq, x0);
  relu_in_place(x0, h);

  float* z = buffer + layout.gates;
  for (std::size_t l = 0; l < m.lstm.size(); ++l) {
    const LstmLayer& layer = m.lstm[l];
    float* xh = buffer + layout.xh[l];
    lstm_product(m, layer, xh, xq, z);
    float* h_l = xh + layer.h_column;
    detail::lstm_gates(z, h, buffer + layout.c[l], h_l);
    if (l + 1 < m.lstm.size()) std::copy(h_l, h_l + h, buffer + layout.xh[l + 1]);
  }
  const LstmLayer& top = m.lstm.back();
  linear(m, m.linear2, buffer + layout.xh.back() + top.h_column, xq, out.data());
}

void step_batch(const RecurrentNet& net, std::span<RecurrentState* const> states, std::span<const float> in,
                std::span<float> out) {
  const RecurrentNet::Impl& m = net.impl();
  const std::size_t count = states.size();
  if (in.size() != count * static_cast<std::size_t>(m.input_size)) precondition_failed("step_batch: in.size() != B * input_size()");
  if (out.size() != count * static_cast<std::size_t>(m.output_size)) {
    precondition_failed("step_batch: out.size() != B * output_size()");
  }
  for (std::size_t b = 0; b < count; ++b) {
    if (states[b] == nullptr || &states[b]->net() != &m) precondition_failed("step_batch: a state was made for another net");
    for (std::size_t a = 0; a < b; ++a) {
      if (states[a] == states[b]) precondition_failed("step_batch: the same state twice");
    }
  }
  const auto& layout = m.layout;
  const int h = m.hidden_size;
  // Pointer tables on the stack: no allocation per step.
  const float* xs[kMaxStepBatch];
  float* ys[kMaxStepBatch];
  std::int8_t* xqs[kMaxStepBatch];
  for (std::size_t first = 0; first < count; first += kMaxStepBatch) {
    const int n = static_cast<int>(std::min<std::size_t>(kMaxStepBatch, count - first));
    auto buffer = [&](int k) { return states[first + k]->buffer(); };
    for (int k = 0; k < n; ++k) xqs[k] = quantised_scratch(m, *states[first + k]);

    for (int k = 0; k < n; ++k) {
      const float* src = in.data() + (first + k) * m.input_size;
      std::copy(src, src + m.input_size, buffer(k) + layout.input);
      xs[k] = buffer(k) + layout.input;
      ys[k] = buffer(k) + layout.xh[0];
    }
    linear_batch(m, m.linear1, xs, n, xqs, ys);
    for (int k = 0; k < n; ++k) relu_in_place(ys[k], h);

    for (std::size_t l = 0; l < m.lstm.size(); ++l) {
      const LstmLayer& layer = m.lstm[l];
      for (int k = 0; k < n; ++k) {
        xs[k] = buffer(k) + layout.xh[l];
        ys[k] = buffer(k) + layout.gates;
      }
      lstm_product_batch(m, layer, xs, n, xqs, ys);
      for (int k = 0; k < n; ++k) {
        float* h_l = buffer(k) + layout.xh[l] + layer.h_column;
        detail::lstm_gates(ys[k], h, buffer(k) + layout.c[l], h_l);
        if (l + 1 < m.lstm.size()) std::copy(h_l, h_l + h, buffer(k) + layout.xh[l + 1]);
      }
    }
    const LstmLayer& top = m.lstm.back();
    for (int k = 0; k < n; ++k) {
      xs[k] = buffer(k) + layout.xh.back() + top.h_column;
      ys[k] = out.data() + (first + k) * m.output_size;
    }
    linear_batch(m, m.linear2, xs, n, xqs, ys);
  }
}

void set_state_from_init_net(const RecurrentNet& net, RecurrentState& state, std::span<const float> joints) {
  const RecurrentNet::Impl& m = net.impl();
  if (&state.net() != &m) precondition_failed("set_state_from_init_net: the state was made for another net");
  if (m.init_net.empty()) precondition_failed("set_state_from_init_net: the net has no init_net");
  if (static_cast<int>(joints.size()) != m.init_net.front().in) {
    precondition_failed("set_state_from_init_net: joints.size() != init_input_size()");
  }
  float* buffer = state.buffer();
  const auto& layout = m.layout;
  const float* x = buffer + layout.init_input;
  std::copy(joints.begin(), joints.end(), buffer + layout.init_input);
  for (std::size_t k = 0; k < m.init_net.size(); ++k) {
    float* y = buffer + layout.init[k];
    detail::matvec(m.init_net[k].weight, x, m.init_net[k].bias.data(), y);
    if (k + 1 < m.init_net.size()) relu_in_place(y, m.init_net[k].out);
    x = y;
  }
  // z viewed as [2 (h, c), layers, H].
  const int h = m.hidden_size;
  const int layers = static_cast<int>(m.lstm.size());
  for (int l = 0; l < layers; ++l) {
    std::copy(x + l * h, x + (l + 1) * h, state.h(l).data());
    std::copy(x + (layers + l) * h, x + (layers + l + 1) * h, state.c(l).data());
  }
}

}  // namespace robustcap::nn
