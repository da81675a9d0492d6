#pragma once
// The memory-bandwidth floor shared by the benchmarks: the time for one thread to read a buffer of
// a given size once (larger than the caches), with 8 independent 16-lane accumulators and the widest
// vector unit the machine has, so that nothing but memory limits it.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <map>
#include <memory>

namespace robustcap::bench {

typedef float StreamV16 __attribute__((vector_size(64)));

// Sum of n floats (n a multiple of 128), one forward stream.
__attribute__((target_clones("avx512f", "avx2", "default"))) inline float stream_sum(const float* data,
                                                                                     std::size_t n) {
  StreamV16 acc[8] = {};
  for (std::size_t i = 0; i < n; i += 128) {
    for (int k = 0; k < 8; ++k) acc[k] += *reinterpret_cast<const StreamV16*>(data + i + 16 * k);
  }
  StreamV16 total = acc[0] + acc[1] + acc[2] + acc[3] + acc[4] + acc[5] + acc[6] + acc[7];
  float s = 0.0f;
  for (int j = 0; j < 16; ++j) s += total[j];
  return s;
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

}  // namespace robustcap::bench
