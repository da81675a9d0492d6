#pragma once
// The memory-bandwidth floor shared by the benchmarks: the time for one thread to read a buffer of
// a given size once (larger than the caches), the fastest way this machine can: 8 independent
// 16-lane accumulators on the widest vector unit, read plainly and with one software prefetch per
// 4 KB page, 32 KB ahead (on the development machine, AMD EPYC Zen 5, that streams ~1.35x faster
// than the hardware prefetchers alone, which stop at page boundaries), whichever is faster. A
// kernel that reads the same bytes cannot beat it by more than noise.
#include <algorithm>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <ctime>
#include <map>
#include <memory>
#include <vector>

#include <benchmark/benchmark.h>

namespace robustcap::bench {

typedef float StreamV16 __attribute__((vector_size(64)));

// Sum of n floats (n a multiple of 128), one forward stream; kPrefetchFloats > 0 adds one
// software prefetch per 1024 floats (4 KB), that many floats ahead.
template <int kPrefetchFloats>
__attribute__((always_inline)) inline float stream_sum_body(const float* data, std::size_t n) {
  StreamV16 acc[8] = {};
  for (std::size_t i = 0; i < n; i += 128) {
    if constexpr (kPrefetchFloats > 0) {
      if (i % 1024 == 0) __builtin_prefetch(data + i + kPrefetchFloats, 0, 3);
    }
    for (int k = 0; k < 8; ++k) acc[k] += *reinterpret_cast<const StreamV16*>(data + i + 16 * k);
  }
  StreamV16 total = acc[0] + acc[1] + acc[2] + acc[3] + acc[4] + acc[5] + acc[6] + acc[7];
  float s = 0.0f;
  for (int j = 0; j < 16; ++j) s += total[j];
  return s;
}

__attribute__((target_clones("avx512f", "avx2", "default"), noinline)) inline float stream_sum(const float* data,
                                                                                                std::size_t n) {
  return stream_sum_body<0>(data, n);
}

__attribute__((target_clones("avx512f", "avx2", "default"), noinline)) inline float stream_sum_prefetched(
    const float* data, std::size_t n) {
  return stream_sum_body<8192>(data, n);
}

struct StreamBuffer {
  explicit StreamBuffer(std::int64_t bytes)
      : floats(static_cast<std::size_t>((bytes / 4 + 127) / 128 * 128)),
        data(static_cast<float*>(std::aligned_alloc(64, floats * sizeof(float)))) {
    for (std::size_t i = 0; i < floats; ++i) data.get()[i] = static_cast<float>(i % 7) * 0.125f;
  }
  struct Free {
    void operator()(float* p) const noexcept { std::free(p); }
  };
  std::size_t floats;
  std::unique_ptr<float, Free> data;
};

// One buffer per size, kept for the whole run (allocated and touched once).
inline StreamBuffer& stream_buffer(std::int64_t bytes) {
  static std::map<std::int64_t, std::unique_ptr<StreamBuffer>> buffers;
  auto& b = buffers[bytes];
  if (!b) b = std::make_unique<StreamBuffer>(bytes);
  return *b;
}

inline double thread_cpu_now() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}
inline double wall_now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

struct Seconds {
  double cpu = 0.0;   // this thread's CPU time
  double wall = 0.0;  // elapsed time
};

// Times a benchmark loop (thread CPU and wall): start it right before the loop.
class LoopTimer {
 public:
  LoopTimer() : cpu0_(thread_cpu_now()), wall0_(wall_now()) {}
  Seconds per_iteration(const benchmark::State& state) const {
    const double n = static_cast<double>(std::max<benchmark::IterationCount>(state.iterations(), 1));
    return {(thread_cpu_now() - cpu0_) / n, (wall_now() - wall0_) / n};
  }

 private:
  double cpu0_, wall0_;
};

// The floor for `bytes`: the median time of one read pass, for the faster of the two read-sums
// (by thread CPU time). Measure it right after the loop it is compared with, so both see the same
// load on a shared machine; thread CPU time is the figure to trust there (it leaves out the time
// other processes held the core), wall time is given too.
inline Seconds floor_seconds(std::int64_t bytes) {
  StreamBuffer& buffer = stream_buffer(bytes);
  const int reps = bytes > (64 << 20) ? 21 : 301;
  auto median_of = [&](float (*sum)(const float*, std::size_t)) {
    std::vector<double> cpu, wall;
    for (int r = 0; r < reps + 2; ++r) {
      const double c0 = thread_cpu_now(), w0 = wall_now();
      benchmark::DoNotOptimize(sum(buffer.data.get(), buffer.floats));
      const double c1 = thread_cpu_now(), w1 = wall_now();
      if (r >= 2) {  // the first passes warm the TLB and the page tables
        cpu.push_back(c1 - c0);
        wall.push_back(w1 - w0);
      }
    }
    auto median = [](std::vector<double>& v) {
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
      return v[v.size() / 2];
    };
    return Seconds{median(cpu), median(wall)};
  };
  const Seconds plain = median_of(&stream_sum);
  const Seconds prefetched = median_of(&stream_sum_prefetched);
  return plain.cpu <= prefetched.cpu ? plain : prefetched;
}

}  // namespace robustcap::bench
