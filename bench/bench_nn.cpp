// nn runtime speed against the memory-bandwidth floor.
//
// A recurrent step at batch 1 is a few matrix-vector products over weights far larger than the
// caches, so its floor is the time to read the weights once. BM_MemoryStreamFloor measures that
// floor directly (a read-sum of a buffer of the same size, one thread; bench/memory_floor.h); every step benchmark
// reports GB/s and floor_ratio = step time / floor time for its own byte count (1.0 = at the floor),
// both in thread CPU time (robust on a shared machine; Google Benchmark's CPU column), and
// floor_ratio_wall in elapsed time.
//
//   build-C/bench_nn --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <map>
#include <memory>
#include <utility>
#include <vector>

#include "memory_floor.h"
#include "nn/matvec.h"
#include "nn/packed_matrix.h"
#include "nn/quantized_matrix.h"
#include "nn/recurrent_net_impl.h"
#include "robustcap/nn/block_shape.h"
#include "robustcap/nn/kernel_path.h"
#include "robustcap/nn/precision.h"
#include "robustcap/nn/recurrent_net.h"

namespace {

using robustcap::nn::BlockShape;
using robustcap::nn::KernelPath;
using robustcap::nn::Precision;
using robustcap::nn::RecurrentNet;
using robustcap::nn::RecurrentState;

using robustcap::bench::stream_buffer;
using robustcap::bench::StreamBuffer;

using robustcap::bench::floor_seconds;
using robustcap::bench::Seconds;
using robustcap::bench::LoopTimer;

void report(benchmark::State& state, std::int64_t bytes, const LoopTimer& timer) {
  const Seconds step = timer.per_iteration(state);
  const Seconds floor = floor_seconds(bytes);
  state.SetBytesProcessed(static_cast<std::int64_t>(state.iterations()) * bytes);
  state.counters["MB"] = static_cast<double>(bytes) / 1e6;
  state.counters["GB/s"] = static_cast<double>(bytes) / 1e9 / step.cpu;  // per CPU second
  state.counters["floor_GB/s"] = static_cast<double>(bytes) / 1e9 / floor.cpu;
  // step time / floor time for the same bytes: 1.0 = at the memory-bandwidth floor.
  state.counters["floor_ratio"] = step.cpu / floor.cpu;
  state.counters["floor_ratio_wall"] = step.wall / floor.wall;
}

struct Net {
  RecurrentNet net;
  std::vector<float> in, out;
};

Net make_net(const BlockShape& shape, std::uint64_t seed) {
  RecurrentNet net = RecurrentNet::from_tensors(robustcap::nn::random_block_tensors(shape, "net", seed), "net");
  std::vector<float> in(net.input_size());
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = 0.01f * static_cast<float>(i % 17) - 0.08f;
  std::vector<float> out(net.output_size());
  return {std::move(net), std::move(in), std::move(out)};
}

// The block at width H with the paper's input/output sizes for that width.
const Net& lstm_net(int hidden) {
  static std::map<int, std::unique_ptr<Net>> nets;
  auto& n = nets[hidden];
  if (!n) {
    BlockShape shape{72, hidden, 69, 2, {}};                        // rnn2-like
    if (hidden == 1024) shape = BlockShape{240, hidden, 3, 2, {}};  // rnn6
    if (hidden == 1280) shape = BlockShape{171, hidden, 69, 2, {}};  // rnn4
    n = std::make_unique<Net>(make_net(shape, static_cast<std::uint64_t>(hidden)));
  }
  return *n;
}

void BM_LstmStep(benchmark::State& state, KernelPath path) {
  const Net& n = lstm_net(static_cast<int>(state.range(0)));
  const KernelPath before = robustcap::nn::active_kernel_path();
  robustcap::nn::set_kernel_path(path);
  RecurrentState s(n.net);
  std::vector<float> out(n.out.size());
  LoopTimer timer;
  for (auto _ : state) {
    robustcap::nn::step(n.net, s, n.in, out);
    benchmark::DoNotOptimize(out.data());
  }
  robustcap::nn::set_kernel_path(before);
  report(state, n.net.step_bytes(), timer);
}

// Offline throughput: B streams per weight pass (step_batch); us_per_stream is the cost of one
// stream's step, floor_ratio compares one batched step with streaming the weights once.
void BM_LstmStepBatch(benchmark::State& state) {
  const Net& n = lstm_net(static_cast<int>(state.range(0)));
  const auto streams = static_cast<std::size_t>(state.range(1));
  std::vector<RecurrentState> states(streams, RecurrentState(n.net));
  std::vector<RecurrentState*> pointers;
  for (auto& s : states) pointers.push_back(&s);
  std::vector<float> in(streams * n.in.size()), out(streams * n.out.size());
  for (std::size_t i = 0; i < in.size(); ++i) in[i] = n.in[i % n.in.size()];
  LoopTimer timer;
  for (auto _ : state) {
    robustcap::nn::step_batch(n.net, pointers, in, out);
    benchmark::DoNotOptimize(out.data());
  }
  const Seconds per_step = timer.per_iteration(state);
  report(state, n.net.step_bytes(), timer);
  state.counters["us_per_stream"] = per_step.cpu * 1e6 / static_cast<double>(streams);
}

// The six nets at the paper's widths, their step weights in `precision` (converted from the fp32
// nets once, as RecurrentNet::with_precision does at load).
const std::vector<Net>& paper_nets(Precision precision = Precision::kFp32) {
  static std::map<Precision, std::vector<Net>> cache;
  std::vector<Net>& nets = cache[precision];
  if (nets.empty()) {
    if (precision == Precision::kFp32) {
      std::uint64_t seed = 1;
      for (const auto& named : robustcap::nn::paper_block_shapes()) nets.push_back(make_net(named.shape, seed++));
    } else {
      for (const auto& n : paper_nets(Precision::kFp32)) nets.push_back({n.net.with_precision(precision), n.in, n.out});
    }
  }
  return nets;
}

std::int64_t paper_step_bytes(Precision precision = Precision::kFp32) {
  std::int64_t bytes = 0;
  for (const auto& n : paper_nets(precision)) bytes += n.net.step_bytes();
  return bytes;
}

// One step of all six nets (rnn2, rnn3, rnn4, rnn6, rnn7, rnn8): the estimator's per-frame network
// cost, its floor that of the bytes its precision streams (int8: weights, row scales, offset sums).
void BM_PaperNetsStep(benchmark::State& state, KernelPath path, Precision precision) {
  if (!robustcap::nn::kernel_path_supported(path)) {
    state.SkipWithError("this CPU lacks the instructions of this kernel path");
    return;
  }
  const auto& nets = paper_nets(precision);
  const KernelPath before = robustcap::nn::active_kernel_path();
  robustcap::nn::set_kernel_path(path);
  std::vector<RecurrentState> states;
  std::vector<std::vector<float>> outs;
  std::int64_t parameters = 0;
  for (const auto& n : nets) {
    states.emplace_back(n.net);
    outs.emplace_back(n.out.size());
    parameters += n.net.parameter_count();
  }
  LoopTimer timer;
  for (auto _ : state) {
    for (std::size_t i = 0; i < nets.size(); ++i) robustcap::nn::step(nets[i].net, states[i], nets[i].in, outs[i]);
    benchmark::ClobberMemory();
  }
  robustcap::nn::set_kernel_path(before);
  state.counters["Mparams"] = static_cast<double>(parameters) / 1e6;
  report(state, paper_step_bytes(precision), timer);
}

// The floor read where the step's weights lie: a read-sum over each matrix of the six nets in step
// order (linear1, the LSTM layers, linear2), in `precision`'s packed form. Against the contiguous
// floor of the same bytes it shows whether the layout (separate matrices, their pages) costs
// anything; against BM_PaperNetsStep, what the kernels cost beyond reading their weights.
void BM_PaperNetsWeightsReadSum(benchmark::State& state, Precision precision) {
  const auto& nets = paper_nets(precision);
  std::vector<std::pair<const float*, std::size_t>> spans;  // float views of the bytes, 512-byte multiples
  std::int64_t bytes = 0;
  const auto add = [&](const void* p, std::size_t b) {
    spans.push_back({static_cast<const float*>(p), b / sizeof(float) / 128 * 128});
    bytes += static_cast<std::int64_t>(b);
  };
  for (const auto& n : nets) {
    const auto& m = n.net.impl();
    const auto linear = [&](const robustcap::nn::detail::LinearLayer& l) {
      if (l.precision == Precision::kFp32) add(l.weight.data(), l.weight.size() * sizeof(float));
      else add(l.weight_bf16.data(), l.weight_bf16.size() * sizeof(std::uint32_t));
    };
    linear(m.linear1);
    for (const auto& l : m.lstm) {
      if (precision == Precision::kFp32) add(l.fused.data(), l.fused.size() * sizeof(float));
      else if (precision == Precision::kBf16) add(l.fused_bf16.data(), l.fused_bf16.size() * sizeof(std::uint32_t));
      else add(l.fused_int8.data(), l.fused_int8.size());
    }
    linear(m.linear2);
  }
  LoopTimer timer;
  for (auto _ : state) {
    float sum = 0;
    for (const auto& [p, n] : spans) sum += robustcap::bench::stream_sum_prefetched(p, n);
    benchmark::DoNotOptimize(sum);
  }
  report(state, bytes, timer);
}

// The floor's two read-sums of as many bytes as BM_PaperNetsStep streams, on their own (its
// floor_ratio is against the faster one, so the slower one shows how much the prefetch gains).
void BM_MemoryStreamFloor(benchmark::State& state, float (*read_sum)(const float*, std::size_t)) {
  const std::int64_t bytes = paper_step_bytes();
  StreamBuffer& buffer = stream_buffer(bytes);
  LoopTimer timer;
  for (auto _ : state) benchmark::DoNotOptimize(read_sum(buffer.data.get(), buffer.floats));
  report(state, bytes, timer);
}

// One matrix-vector product over a matrix of `MB` (range 1) megabytes of `precision` weights
// (range 0: 0 fp32, 1 bf16, 2 int8), range 2 columns (int8: two groups of half, as a fused LSTM
// layer), against the floor of its own bytes: the kernels without the rest of a step.
void BM_Matvec(benchmark::State& state) {
  const auto precision = static_cast<Precision>(state.range(0));
  const int cols = static_cast<int>(state.range(2));
  const int element = precision == Precision::kFp32 ? 4 : precision == Precision::kBf16 ? 2 : 1;
  const int rows = static_cast<int>(state.range(1) * 1000000 / (static_cast<std::int64_t>(cols) * element)) / 8 * 8;
  robustcap::nn::detail::PackedMatrix m(rows, cols);
  std::vector<float> w(static_cast<std::size_t>(rows) * cols);
  for (std::size_t i = 0; i < w.size(); ++i) w[i] = 0.001f * static_cast<float>(static_cast<int>(i % 255) - 127);
  m.set_columns(w.data(), cols, 0);
  w = {};
  std::vector<float> x(cols), bias(rows, 0.5f), y(rows);
  for (int i = 0; i < cols; ++i) x[i] = 0.01f * static_cast<float>(i % 13) - 0.05f;
  std::vector<std::int32_t> xq_storage(cols + 2 * static_cast<std::size_t>(rows) + 64);  // int8 scratch, 4-byte aligned
  auto* xq_data = reinterpret_cast<std::int8_t*>(xq_storage.data());
  std::int64_t bytes = 0;
  LoopTimer* timer = nullptr;
  if (precision == Precision::kFp32) {
    bytes = m.bytes();
    LoopTimer t;
    timer = &t;
    for (auto _ : state) {
      robustcap::nn::detail::matvec(m, x.data(), bias.data(), y.data());
      benchmark::DoNotOptimize(y.data());
    }
    report(state, bytes, t);
  } else if (precision == Precision::kBf16) {
    const robustcap::nn::detail::PackedBf16Matrix b(m);
    m = {};
    bytes = b.bytes();
    LoopTimer t;
    for (auto _ : state) {
      robustcap::nn::detail::matvec(b, x.data(), bias.data(), y.data());
      benchmark::DoNotOptimize(y.data());
    }
    report(state, bytes, t);
  } else {
    const robustcap::nn::detail::Int8Group groups[] = {{0, cols / 2, 0}, {cols / 2, cols / 2, 0}};
    const robustcap::nn::detail::PackedInt8Matrix q(m, groups);
    m = {};
    bytes = q.bytes();
    LoopTimer t;
    for (auto _ : state) {
      robustcap::nn::detail::matvec(q, x.data(), bias.data(), xq_data, y.data());
      benchmark::DoNotOptimize(y.data());
    }
    report(state, bytes, t);
  }
  (void)timer;
}

BENCHMARK_CAPTURE(BM_LstmStep, best, robustcap::nn::best_kernel_path())
    ->Arg(64)->Arg(512)->Arg(1024)->Arg(1280)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_Matvec)->ArgsProduct({{0, 1, 2}, {60, 240}, {1024, 4096}})->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_LstmStep, portable, KernelPath::kPortable)->Arg(1280)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_LstmStepBatch)->Args({1280, 1})->Args({1280, 4})->Args({1280, 16})->Args({1280, 32})->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_PaperNetsWeightsReadSum, fp32, Precision::kFp32)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsWeightsReadSum, bf16, Precision::kBf16)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsWeightsReadSum, int8, Precision::kInt8)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_MemoryStreamFloor, plain, &robustcap::bench::stream_sum)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_MemoryStreamFloor, page_prefetch, &robustcap::bench::stream_sum_prefetched)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsStep, best, robustcap::nn::best_kernel_path(), Precision::kFp32)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsStep, avx2, KernelPath::kAvx2, Precision::kFp32)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsStep, portable, KernelPath::kPortable, Precision::kFp32)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsStep, bf16_best, robustcap::nn::best_kernel_path(), Precision::kBf16)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsStep, bf16_avx2, KernelPath::kAvx2, Precision::kBf16)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsStep, int8_best, robustcap::nn::best_kernel_path(), Precision::kInt8)
    ->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsStep, int8_avxvnni, KernelPath::kAvxVnni, Precision::kInt8)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsStep, int8_avx2, KernelPath::kAvx2, Precision::kInt8)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_PaperNetsStep, int8_portable, KernelPath::kPortable, Precision::kInt8)
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
