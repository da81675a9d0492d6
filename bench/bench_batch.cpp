// BM_BatchedRun/paper/<precision>/threads:<N>: offline throughput of the batched runner
// (fusion::run_sequences) at the paper's widths (random weights, bench/paper_weights.h; built-in
// body): nn::kMaxStepBatch (32) sequences in lockstep per thread, each weight pass serving all of them. Reports
// `frames_per_s` (wall) and `x_single` = that rate over the fp32 single-stream rate (one
// Estimator::step after another on one thread), measured in the same run by BM_SingleStream.
// BM_BatchPhases splits one lockstep step of 32 streams into its network calls and the per-stream
// work between them (pose, FK of step 17, root), to show where the time goes.
#include <benchmark/benchmark.h>

#include "memory_floor.h"
#include "paper_weights.h"

#include <time.h>

#include <chrono>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <random>
#include <span>
#include <string>
#include <vector>

#include "robustcap/body/body_model.h"
#include "robustcap/fusion/batch_runner.h"
#include "robustcap/fusion/estimator.h"
#include "robustcap/fusion/estimator_batch.h"
#include "robustcap/fusion/method_weights.h"
#include "robustcap/nn/precision.h"

namespace {

using namespace robustcap;

constexpr int kSequencesPerThread = nn::kMaxStepBatch;
constexpr int kFramesPerSequence = 120;

struct Shared {
  const fusion::MethodWeights& fp32 = bench::paper_weights();
  body::BodyModel body = body::BodyModel::default_body();
  const fusion::MethodWeights& weights(nn::Precision p) const { return bench::paper_weights(p); }
};
Shared& shared() {
  static Shared s;
  return s;
}

// A sequence of plausible frames (a person ~5 m in front of the camera, upright, IMUs near
// identity) whose confidence wanders through the high, lerp and low regimes; `seed` varies it.
fusion::SensorRecording make_recording(int frames, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  fusion::SensorRecording r;
  r.source = "synthetic " + std::to_string(seed);
  r.frames = frames;
  r.gravity = math::Vec3f(0.0f, 1.0f, 0.0f);
  const math::Mat3f upright = math::Vec3f(1.0f, -1.0f, -1.0f).asDiagonal();  // body Y-up in the camera's Y-down
  for (int t = 0; t < frames; ++t) {
    const float c = 0.75f + 0.2f * std::sin(0.05f * static_cast<float>(t) + static_cast<float>(seed));
    for (int n = 0; n < 33; ++n) {
      r.kp2d.push_back(0.05f * u(rng));
      r.kp2d.push_back(-0.1f + 0.2f * static_cast<float>(n) / 33.0f + 0.01f * u(rng));
      r.kp2d.push_back(c);
    }
    for (int i = 0; i < 6; ++i) {
      for (int d = 0; d < 3; ++d) r.imu_acc.push_back(u(rng));
      const math::Mat3f R =
          upright * math::axis_angle_to_matrix<float>(math::Vec3f(0.1f * u(rng), 0.1f * u(rng), 0.1f * u(rng)));
      for (int k = 0; k < 9; ++k) r.imu_ori.push_back(R(k / 3, k % 3));
    }
  }
  return r;
}

const std::vector<fusion::SensorRecording>& recordings(int count) {
  static std::map<int, std::vector<fusion::SensorRecording>> cache;
  auto& v = cache[count];
  for (int i = static_cast<int>(v.size()); i < count; ++i) v.push_back(make_recording(kFramesPerSequence, 100 + i));
  return v;
}

// fp32 frames per second of one stream stepped alone on this thread (the baseline).
double single_stream_rate() {
  static const double rate = [] {
    Shared& s = shared();
    const fusion::SensorRecording& r = recordings(1).front();
    fusion::Estimator estimator(s.fp32, s.body);
    fusion::SequenceResult result;
    run_sequence(estimator, r, result);  // warm
    const double start = bench::wall_now();
    int frames = 0;
    while (bench::wall_now() - start < 1.0) {
      run_sequence(estimator, r, result);
      frames += r.frames;
    }
    return frames / (bench::wall_now() - start);
  }();
  return rate;
}

void BM_SingleStream(benchmark::State& state) {
  Shared& s = shared();
  const fusion::SensorRecording& r = recordings(1).front();
  fusion::Estimator estimator(s.fp32, s.body);
  fusion::SequenceResult result;
  std::int64_t frames = 0;
  for (auto _ : state) {
    run_sequence(estimator, r, result);
    frames += r.frames;
  }
  state.counters["frames_per_s"] = benchmark::Counter(static_cast<double>(frames), benchmark::Counter::kIsRate);
}

void BM_BatchedRun(benchmark::State& state, nn::Precision precision) {
  Shared& s = shared();
  const int threads = static_cast<int>(state.range(0));
  const fusion::MethodWeights& weights = s.weights(precision);
  const std::vector<fusion::SensorRecording>& all = recordings(kSequencesPerThread * threads);
  fusion::BatchRunOptions options;
  options.threads = threads;
  options.batch = nn::kMaxStepBatch;
  const double single = single_stream_rate();
  std::int64_t frames = 0;
  double seconds = 0, cpu_seconds = 0;
  auto process_cpu_now = [] {
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
  };
  for (auto _ : state) {
    const double start = bench::wall_now(), cpu_start = process_cpu_now();
    const std::vector<fusion::SequenceResult> results = fusion::run_sequences(weights, s.body, fusion::EstimatorOptions{}, all, options);
    seconds += bench::wall_now() - start;
    cpu_seconds += process_cpu_now() - cpu_start;
    for (const auto& r : results) frames += r.frames;
    benchmark::DoNotOptimize(results.data());
  }
  const double rate = frames / seconds;
  state.counters["frames_per_s"] = rate;
  state.counters["single_fp32_frames_per_s"] = single;
  state.counters["x_single"] = rate / single;
  // The rate if every worker had a core to itself: frames over the workers' CPU time per thread. On
  // a machine shared with other work it shows what the wall-clock rate hides; on an idle one the two agree.
  state.counters["frames_per_cpu_s_x_threads"] = frames / (cpu_seconds / threads);
  state.counters["streams"] = static_cast<double>(all.size());
}

// One lockstep step of nn::kMaxStepBatch streams, timed by part: the whole step, and the network calls alone
// (the same nn::step_batch calls on the same sizes); the rest is the per-stream work.
void BM_BatchPhases(benchmark::State& state) {
  Shared& s = shared();
  const int count = nn::kMaxStepBatch;
  const std::vector<fusion::SensorRecording>& recs = recordings(count);
  std::vector<fusion::Estimator> estimators;
  for (int k = 0; k < count; ++k) estimators.emplace_back(s.fp32, s.body);
  std::vector<fusion::Estimator*> streams;
  for (auto& e : estimators) streams.push_back(&e);
  std::vector<fusion::SensorFrame> frames(count);
  std::vector<fusion::FrameOptions> frame_options(count);
  std::vector<fusion::Estimate> estimates(count);
  std::vector<Status> statuses(count);
  for (int k = 0; k < count; ++k) {
    const auto& r = recs[static_cast<std::size_t>(k)];
    for (int n = 0; n < 33; ++n)
      for (int d = 0; d < 3; ++d) frames[k].kp2d[n][d] = r.kp2d[static_cast<std::size_t>(n * 3 + d)];
    // 0: the recordings' own mix of regimes; 1: every stream high; 2: every stream low.
    if (state.range(0) > 0)
      for (int n = 0; n < 33; ++n) frames[k].kp2d[n][2] = state.range(0) == 1 ? 0.9f : 0.3f;
    for (int i = 0; i < 6; ++i) {
      for (int d = 0; d < 3; ++d) frames[k].acc_camera[i][d] = r.imu_acc[static_cast<std::size_t>(i * 3 + d)];
      for (int q = 0; q < 9; ++q) frames[k].camera_R_bone[i](q / 3, q % 3) = r.imu_ori[static_cast<std::size_t>(i * 9 + q)];
    }
  }
  fusion::EstimatorBatch batch(count, /*defer_vision_updater=*/true);  // as the batched runner
  // Networks alone: each of the six stepped once for all the streams.
  std::vector<std::vector<nn::RecurrentState>> states(fusion::kNumNets);
  std::vector<std::vector<float>> in(fusion::kNumNets), out(fusion::kNumNets);
  std::vector<std::vector<nn::RecurrentState*>> ptrs(fusion::kNumNets);
  for (int i = 0; i < fusion::kNumNets; ++i) {
    const auto n = static_cast<fusion::Net>(i);
    for (int k = 0; k < count; ++k) states[i].emplace_back(s.fp32.net(n));
    for (auto& st : states[i]) ptrs[i].push_back(&st);
    in[i].assign(static_cast<std::size_t>(count * fusion::net_input_size(n)), 0.1f);
    out[i].resize(static_cast<std::size_t>(count * fusion::net_output_size(n)));
  }
  int regimes[3] = {0, 0, 0};
  batch.step(streams, frames, frame_options, estimates, statuses);
  for (const auto& e : estimates) ++regimes[e.branches.high ? 2 : e.branches.lerp ? 1 : 0];
  state.counters["streams_high"] = regimes[2];
  state.counters["streams_low"] = regimes[0];
  double step_s = 0, nets_s = 0;
  for (auto _ : state) {
    double t0 = bench::wall_now();
    batch.step(streams, frames, frame_options, estimates, statuses);
    double t1 = bench::wall_now();
    for (int i = 0; i < fusion::kNumNets; ++i)
      nn::step_batch(s.fp32.net(static_cast<fusion::Net>(i)), ptrs[i], in[i], out[i]);
    double t2 = bench::wall_now();
    step_s += t1 - t0;
    nets_s += t2 - t1;
  }
  const double iters = static_cast<double>(state.iterations());
  state.counters["step_us"] = 1e6 * step_s / iters;
  state.counters["six_nets_us"] = 1e6 * nets_s / iters;
  state.counters["per_stream_work_us"] = 1e6 * (step_s - nets_s) / iters;
  state.counters["frames_per_s_1thread"] = count * iters / step_s;
  std::int64_t macs = 0;
  for (int i = 0; i < fusion::kNumNets; ++i) macs += s.fp32.net(static_cast<fusion::Net>(i)).step_bytes() / 4;
  state.counters["nets_GMAC_per_s"] = 1e-9 * static_cast<double>(macs) * count * iters / nets_s;
}

BENCHMARK(BM_SingleStream)->Name("BM_SingleStream/paper/fp32")->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_BatchedRun, fp32, nn::Precision::kFp32)
    ->Name("BM_BatchedRun/paper/fp32")->ArgName("threads")->Arg(1)->Arg(2)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_BatchedRun, bf16, nn::Precision::kBf16)
    ->Name("BM_BatchedRun/paper/bf16")->ArgName("threads")->Arg(1)->Arg(2)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(BM_BatchedRun, int8, nn::Precision::kInt8)
    ->Name("BM_BatchedRun/paper/int8")->ArgName("threads")->Arg(1)->Arg(2)->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_BatchPhases)->Name("BM_BatchPhases/paper/fp32/" + std::to_string(nn::kMaxStepBatch) + "_streams")->ArgName("all_high_or_low")->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
