// The matrix-vector kernels. One body, compiled three times: plain C++ (portable), and with the
// GCC/Clang vector extension inside functions built for AVX2 and AVX-512F, picked at run time, so
// the library itself needs no -march flag.
#include "nn/matvec.h"

#include <algorithm>
#include <cstring>

// Bit-identical paths need every product rounded before it is added. GCC contracts a*b+c into an
// FMA by default even in ISO C++ mode whenever the target has FMA (AVX2, AVX-512), which would
// make the wide paths differ from the portable one; switch contraction off for this file.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=off")
#elif defined(__clang__)
#pragma clang fp contract(off)
#endif

namespace robustcap::nn::detail {

namespace {

// Software prefetch distance, in floats (8 KB ahead of the chunk being read). The hardware
// prefetchers alone left the AVX-512 kernel at ~1.4-1.6x the read-sum floor on the development
// machine (AMD EPYC, 1 thread); one prefetch per cache line 8 KB ahead brought it to ~1.2x.
// Prefetching past the end of the matrix is harmless (a prefetch never faults).
// ROBUSTCAP_NN_PREFETCH_FLOATS=0 at compile time switches it off (for A/B measurements).
#ifndef ROBUSTCAP_NN_PREFETCH_FLOATS
#define ROBUSTCAP_NN_PREFETCH_FLOATS 2048
#endif
constexpr int kPrefetchFloats = ROBUSTCAP_NN_PREFETCH_FLOATS;

inline void prefetch_chunk(const float* p) noexcept {
#if defined(__GNUC__)
  if constexpr (kPrefetchFloats > 0)
    for (int r = 0; r < kBlockRows; ++r) __builtin_prefetch(p + kPrefetchFloats + r * kLanes, 0, 3);
#else
  (void)p;
#endif
}

// The lane reduction shared by all paths: lanes[j] += lanes[j + w] for w = 8, 4, 2, 1.
inline float reduce_lanes(float* lanes) noexcept {
  for (int width = kLanes / 2; width >= 1; width /= 2) {
    for (int j = 0; j < width; ++j) lanes[j] += lanes[j + width];
  }
  return lanes[0];
}

void matvec_portable(const PackedMatrix& w, const float* x, const float* bias, float* y) noexcept {
  const int chunks = w.chunks();
  const float* p = w.data();
  for (int block = 0; block < w.row_blocks(); ++block) {
    float acc[kBlockRows][kLanes] = {};
    for (int k = 0; k < chunks; ++k) {
      const float* xk = x + k * kLanes;
      prefetch_chunk(p);
      for (int r = 0; r < kBlockRows; ++r) {
        for (int j = 0; j < kLanes; ++j) acc[r][j] += p[r * kLanes + j] * xk[j];
      }
      p += kBlockRows * kLanes;
    }
    const int row0 = block * kBlockRows;
    const int n = std::min(kBlockRows, w.rows() - row0);
    for (int r = 0; r < n; ++r) y[row0 + r] = reduce_lanes(acc[r]) + bias[row0 + r];
  }
}

void matvec_batch_portable(const PackedMatrix& w, const float* const* xs, int count, const float* bias,
                           float* const* ys) noexcept {
  const int chunks = w.chunks();
  const std::size_t block_floats = static_cast<std::size_t>(chunks) * kBlockRows * kLanes;
  for (int block = 0; block < w.row_blocks(); ++block) {
    const int row0 = block * kBlockRows;
    const int n = std::min(kBlockRows, w.rows() - row0);
    for (int v = 0; v < count; ++v) {
      const float* p = w.data() + block * block_floats;
      float acc[kBlockRows][kLanes] = {};
      for (int k = 0; k < chunks; ++k) {
        const float* xk = xs[v] + k * kLanes;
        if (v == 0) prefetch_chunk(p);
        for (int r = 0; r < kBlockRows; ++r) {
          for (int j = 0; j < kLanes; ++j) acc[r][j] += p[r * kLanes + j] * xk[j];
        }
        p += kBlockRows * kLanes;
      }
      for (int r = 0; r < n; ++r) ys[v][row0 + r] = reduce_lanes(acc[r]) + bias[row0 + r];
    }
  }
}

#if defined(__GNUC__) && defined(__x86_64__)
#define ROBUSTCAP_HAVE_X86_PATHS 1

typedef float V16 __attribute__((vector_size(64)));

// Inlined into each target-specific caller, where V16 arithmetic becomes one zmm or two ymm ops.
__attribute__((always_inline)) inline void matvec_vector_body(const PackedMatrix& w, const float* x,
                                                              const float* bias, float* y) noexcept {
  const int chunks = w.chunks();
  const float* p = w.data();
  for (int block = 0; block < w.row_blocks(); ++block) {
    V16 acc[kBlockRows] = {};
    for (int k = 0; k < chunks; ++k) {
      V16 xk;
      std::memcpy(&xk, x + k * kLanes, sizeof(xk));  // input need not be aligned; it sits in L1
      prefetch_chunk(p);
      for (int r = 0; r < kBlockRows; ++r) {
        const V16 wr = *reinterpret_cast<const V16*>(p + r * kLanes);  // 64-byte aligned by packing
        acc[r] += wr * xk;
      }
      p += kBlockRows * kLanes;
    }
    const int row0 = block * kBlockRows;
    const int n = std::min(kBlockRows, w.rows() - row0);
    for (int r = 0; r < n; ++r) {
      float lanes[kLanes];
      std::memcpy(lanes, &acc[r], sizeof(lanes));
      y[row0 + r] = reduce_lanes(lanes) + bias[row0 + r];
    }
  }
}

// Batch body: per row block, vectors in groups of kGroup share each weight load (kGroup *
// kBlockRows accumulators must fit the register file: 2 for AVX-512's 32 zmm, 1 for AVX2's 16 ymm).
template <int kGroup>
__attribute__((always_inline)) inline void matvec_batch_group(const float* block_data, int chunks, const float* const* xs,
                                                              V16 (&acc)[kGroup][kBlockRows]) noexcept {
  const float* p = block_data;
  for (int g = 0; g < kGroup; ++g) {
    for (int r = 0; r < kBlockRows; ++r) acc[g][r] = V16{};
  }
  for (int k = 0; k < chunks; ++k) {
    V16 xk[kGroup];
    for (int g = 0; g < kGroup; ++g) std::memcpy(&xk[g], xs[g] + k * kLanes, sizeof(V16));
    prefetch_chunk(p);
    for (int r = 0; r < kBlockRows; ++r) {
      const V16 wr = *reinterpret_cast<const V16*>(p + r * kLanes);
      for (int g = 0; g < kGroup; ++g) acc[g][r] += wr * xk[g];
    }
    p += kBlockRows * kLanes;
  }
}

template <int kGroup>
__attribute__((always_inline)) inline void matvec_batch_body(const PackedMatrix& w, const float* const* xs, int count,
                                                             const float* bias, float* const* ys) noexcept {
  const int chunks = w.chunks();
  const std::size_t block_floats = static_cast<std::size_t>(chunks) * kBlockRows * kLanes;
  for (int block = 0; block < w.row_blocks(); ++block) {
    const float* block_data = w.data() + block * block_floats;
    const int row0 = block * kBlockRows;
    const int n = std::min(kBlockRows, w.rows() - row0);
    auto store = [&](const V16* acc, float* y) {
      for (int r = 0; r < n; ++r) {
        float lanes[kLanes];
        std::memcpy(lanes, &acc[r], sizeof(lanes));
        y[row0 + r] = reduce_lanes(lanes) + bias[row0 + r];
      }
    };
    int v = 0;
    for (; v + kGroup <= count; v += kGroup) {
      V16 acc[kGroup][kBlockRows];
      matvec_batch_group<kGroup>(block_data, chunks, xs + v, acc);
      for (int g = 0; g < kGroup; ++g) store(acc[g], ys[v + g]);
    }
    for (; v < count; ++v) {
      V16 acc[1][kBlockRows];
      matvec_batch_group<1>(block_data, chunks, xs + v, acc);
      store(acc[0], ys[v]);
    }
  }
}

__attribute__((target("avx2"))) void matvec_batch_avx2(const PackedMatrix& w, const float* const* xs, int count,
                                                       const float* bias, float* const* ys) noexcept {
  matvec_batch_body<1>(w, xs, count, bias, ys);
}

__attribute__((target("avx512f"))) void matvec_batch_avx512(const PackedMatrix& w, const float* const* xs, int count,
                                                            const float* bias, float* const* ys) noexcept {
  matvec_batch_body<2>(w, xs, count, bias, ys);
}

__attribute__((target("avx2"))) void matvec_avx2(const PackedMatrix& w, const float* x, const float* bias,
                                                 float* y) noexcept {
  matvec_vector_body(w, x, bias, y);
}

__attribute__((target("avx512f"))) void matvec_avx512(const PackedMatrix& w, const float* x,
                                                      const float* bias, float* y) noexcept {
  matvec_vector_body(w, x, bias, y);
}
#endif

}  // namespace

void matvec(KernelPath path, const PackedMatrix& w, const float* x, const float* bias, float* y) noexcept {
  switch (path) {
#ifdef ROBUSTCAP_HAVE_X86_PATHS
    case KernelPath::kAvx512:
      matvec_avx512(w, x, bias, y);
      return;
    case KernelPath::kAvx2:
      matvec_avx2(w, x, bias, y);
      return;
#endif
    default:
      matvec_portable(w, x, bias, y);
      return;
  }
}

void matvec_batch(KernelPath path, const PackedMatrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept {
  switch (path) {
#ifdef ROBUSTCAP_HAVE_X86_PATHS
    case KernelPath::kAvx512:
      matvec_batch_avx512(w, xs, count, bias, ys);
      return;
    case KernelPath::kAvx2:
      matvec_batch_avx2(w, xs, count, bias, ys);
      return;
#endif
    default:
      matvec_batch_portable(w, xs, count, bias, ys);
      return;
  }
}

void matvec_batch(const PackedMatrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept {
  matvec_batch(active_kernel_path(), w, xs, count, bias, ys);
}

void matvec(const PackedMatrix& w, const float* x, const float* bias, float* y) noexcept {
  matvec(active_kernel_path(), w, x, bias, y);
}

}  // namespace robustcap::nn::detail
