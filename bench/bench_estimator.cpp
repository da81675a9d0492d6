// BM_EstimatorStep/paper: one full estimator step at the paper's widths (spec §3.5; random weights,
// built-in body), in the high-confidence regime (rnn4 + rnn6 on real data) and in the low regime
// (vision updater: synthetic landmarks, then rnn6 + rnn4). BM_MemoryFloor streams as many bytes as
// the weights one step reads: a step cannot be faster than that on a memory-bound machine.
// Each step benchmark reports `x_floor` = its time over the floor's (bench/memory_floor.h).
// The .../bf16 and .../int8 variants run the same step on MethodWeights::with_precision of the
// same weights, each against the floor of the bytes its own precision streams.
#include <benchmark/benchmark.h>

#include "memory_floor.h"
#include "paper_weights.h"

#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/io/tensor.h"
#include "robustcap/nn/precision.h"

namespace {

using namespace robustcap;

struct Shared {
  const fusion::MethodWeights& weights = bench::paper_weights();
  body::BodyModel body = body::BodyModel::default_body();
  const fusion::MethodWeights& at(nn::Precision precision) const { return bench::paper_weights(precision); }
};
Shared& shared() {
  static Shared s;
  return s;
}

// A plausible frame: a person ~5 m in front of the camera, upright, IMUs near identity.
fusion::SensorFrame make_frame(float confidence) {
  fusion::SensorFrame f;
  std::mt19937 rng(99);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int n = 0; n < 33; ++n) f.kp2d[n] = {0.05f * u(rng), -0.1f + 0.2f * n / 33.0f, confidence};
  const math::Mat3f upright = math::Vec3f(1.0f, -1.0f, -1.0f).asDiagonal();  // body Y-up in the camera's Y-down
  for (int i = 0; i < 6; ++i) {
    f.acc_camera[i] = math::Vec3f(u(rng), u(rng), u(rng));
    f.camera_R_bone[i] = upright * math::axis_angle_to_matrix<float>(math::Vec3f(0.1f * u(rng), 0.1f * u(rng), 0.1f * u(rng)));
  }
  return f;
}

void step_benchmark(benchmark::State& state, float confidence, nn::Precision precision = nn::Precision::kFp32) {
  Shared& s = shared();
  const fusion::MethodWeights& weights = s.at(precision);
  fusion::Estimator estimator(weights, s.body);
  const fusion::SensorFrame frame = make_frame(confidence);
  fusion::FrameOptions first;
  first.first_frame = true;
  fusion::Estimate estimate;
  (void)estimator.step(frame, first, estimate);
  const fusion::FrameOptions next;
  const bench::LoopTimer timer;
  for (auto _ : state) {
    const Status st = estimator.step(frame, next, estimate);
    benchmark::DoNotOptimize(estimate.p_camera_root.data());
    if (!st.ok()) state.SkipWithError(std::string(st.message()).c_str());
  }
  const bench::Seconds step = timer.per_iteration(state);
  const std::int64_t bytes = weights.step_bytes();
  const bench::Seconds floor = bench::floor_seconds(bytes);
  state.SetBytesProcessed(state.iterations() * bytes);
  state.counters["weight_MB"] = bytes / 1e6;
  state.counters["floor_us"] = floor.cpu * 1e6;
  // Thread CPU time over the floor's (1.0 = at the floor); x_floor_wall in elapsed time.
  state.counters["x_floor"] = step.cpu / floor.cpu;
  state.counters["x_floor_wall"] = step.wall / floor.wall;
  state.counters["high_regime"] = estimate.branches.high;
  state.counters["vision_updater"] = estimate.branches.vision_updater;
}

void BM_EstimatorStep_paper_high(benchmark::State& state) { step_benchmark(state, 0.9f); }
void BM_EstimatorStep_paper_low(benchmark::State& state) { step_benchmark(state, 0.3f); }
void BM_EstimatorStep_paper(benchmark::State& state, float confidence, nn::Precision precision) {
  step_benchmark(state, confidence, precision);
}

// The one-off conversion of the fp32 paper-width weights (at load, with --precision), against the
// time to read their fp32 bytes once.
void BM_WithPrecision(benchmark::State& state, nn::Precision precision) {
  const fusion::MethodWeights& weights = shared().weights;
  const bench::LoopTimer timer;
  for (auto _ : state) {
    fusion::MethodWeights converted = weights.with_precision(precision);
    benchmark::DoNotOptimize(&converted);
  }
  const bench::Seconds convert = timer.per_iteration(state);
  const bench::Seconds floor = bench::floor_seconds(weights.step_bytes());
  state.counters["fp32_MB"] = weights.step_bytes() / 1e6;
  state.counters["x_read"] = convert.cpu / floor.cpu;
}

// The floor's two read-sums on their own (x_floor takes the faster).
void BM_MemoryFloor(benchmark::State& state, float (*read_sum)(const float*, std::size_t)) {
  const std::int64_t bytes = shared().weights.step_bytes();
  const bench::StreamBuffer& buffer = bench::stream_buffer(bytes);
  for (auto _ : state) benchmark::DoNotOptimize(read_sum(buffer.data.get(), buffer.floats));
  state.SetBytesProcessed(state.iterations() * bytes);
  state.counters["weight_MB"] = bytes / 1e6;
}

BENCHMARK(BM_EstimatorStep_paper_high)->Name("BM_EstimatorStep/paper/high_confidence")->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_EstimatorStep_paper_low)->Name("BM_EstimatorStep/paper/low_confidence")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_EstimatorStep_paper, high_confidence_bf16, 0.9f, nn::Precision::kBf16)
    ->Name("BM_EstimatorStep/paper/high_confidence/bf16")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_EstimatorStep_paper, low_confidence_bf16, 0.3f, nn::Precision::kBf16)
    ->Name("BM_EstimatorStep/paper/low_confidence/bf16")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_EstimatorStep_paper, high_confidence_int8, 0.9f, nn::Precision::kInt8)
    ->Name("BM_EstimatorStep/paper/high_confidence/int8")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_EstimatorStep_paper, low_confidence_int8, 0.3f, nn::Precision::kInt8)
    ->Name("BM_EstimatorStep/paper/low_confidence/int8")->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_WithPrecision, bf16, nn::Precision::kBf16)->Iterations(3)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_WithPrecision, int8, nn::Precision::kInt8)->Iterations(3)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_MemoryFloor, plain, &bench::stream_sum)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_MemoryFloor, page_prefetch, &bench::stream_sum_prefetched)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
