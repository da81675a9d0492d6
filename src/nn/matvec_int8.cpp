// The int8 matrix-vector kernels (matvec.h): per-row int8 weights, per-step int8 inputs, exact int32
// dot products, one shared fp32 epilogue.
//
// Every path computes the same integers (integer sums do not depend on their order), then the same
// scalar epilogue, so all paths give the same bits:
// - portable: plain C++ over s8 x s8;
// - avx2 (also used by "avx512", AVX-512F without VNNI): sign-extend 16 bytes to int16 and
//   vpmaddwd, exact (|q| <= 127, pair sums far from int32's range; vpmaddubsw is not used: its int16
//   pair sums saturate);
// - avxvnni / avx512vnni: vpdpbusd, which multiplies u8 by s8: the inputs are offset by 128 (an xor
//   of the sign bit) and 128 * (sum of the row's q), precomputed at load, is subtracted.
// Worst case |dot| <= 255 * 127 * columns, inside int32 for up to 66,000 columns per group.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#include "nn/matvec.h"

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#define ROBUSTCAP_HAVE_X86_PATHS 1
#endif
// GCC 12 warns inside its own AVX-512 intrinsics (the self-initialised "undefined" vectors of
// _mm512_reduce_* / shuffles), a false positive.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

// The epilogue's products and sums stay separately rounded on every path (no FMA contraction).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=off")
#elif defined(__clang__)
#pragma clang fp contract(off)
#endif

namespace robustcap::nn::detail {

namespace {

constexpr std::uintptr_t kPageBytes = 4096;
constexpr std::uintptr_t kChunkBytes = kBlockRows * kInt8Lanes;  // 512 B: one chunk of a row block
// One software prefetch per 4 KB page, 32 KB ahead, as the fp32 kernels (matvec.cpp). Measured on
// the development machine (paper-width int8 nets and one 60 MB matrix): 16-128 KB ahead, one per
// 1-4 KB, and the locality hints 0-3 all within the noise; none at all ~1.6x slower. The macros
// are for A/B measurements.
#ifndef ROBUSTCAP_NN_INT8_PREFETCH_BYTES
#define ROBUSTCAP_NN_INT8_PREFETCH_BYTES 32768
#endif
#ifndef ROBUSTCAP_NN_INT8_PREFETCH_STRIDE
#define ROBUSTCAP_NN_INT8_PREFETCH_STRIDE 4096
#endif
constexpr int kPrefetchBytes = ROBUSTCAP_NN_INT8_PREFETCH_BYTES;
constexpr std::uintptr_t kPrefetchStride = ROBUSTCAP_NN_INT8_PREFETCH_STRIDE;
static_assert(kPageBytes % kChunkBytes == 0);
constexpr int kMaxStepBatchInt8 = 32;  // vectors per pass of matvec_batch (their scales on the stack)

// One software prefetch per 4 KB page of weights (the reasoning of matvec.cpp).
__attribute__((always_inline)) inline void prefetch_chunk(const std::int8_t* p) noexcept {
#if defined(__GNUC__)
  if ((reinterpret_cast<std::uintptr_t>(p) & (kPrefetchStride - 1)) < kChunkBytes) __builtin_prefetch(p + kPrefetchBytes, 0, 3);
#else
  (void)p;
#endif
}

// (The x86 dots() are inlined into their flattened callers below; always_inline would fail in the
// generic int8_body, which has no target attributes.)
// The exact dot products of the kBlockRows rows of one block's column group with its inputs:
// p = the group's first chunk in the block, xq = the group's first input byte, offsets = the
// rows' 128 * sum(q) (used by the u8 x s8 kernels); out receives the kBlockRows sums.
struct PortableDots {
  static void dots(const std::int8_t* p, int chunks, const std::int8_t* xq, const std::int32_t*, bool prefetch,
                   std::int32_t* out) noexcept {
    std::int32_t acc[kBlockRows] = {};
    for (int k = 0; k < chunks; ++k) {
      const std::int8_t* xk = xq + k * kInt8Lanes;
      if (prefetch) prefetch_chunk(p);
      for (int r = 0; r < kBlockRows; ++r) {
        std::int32_t sum = 0;
        for (int j = 0; j < kInt8Lanes; ++j) sum += static_cast<std::int32_t>(p[r * kInt8Lanes + j]) * xk[j];
        acc[r] += sum;
      }
      p += kChunkBytes;
    }
    for (int r = 0; r < kBlockRows; ++r) out[r] = acc[r];
  }
};

#ifdef ROBUSTCAP_HAVE_X86_PATHS

__attribute__((target("avx2"), always_inline)) inline std::int32_t sum_lanes(__m256i v) noexcept {
  __m128i s = _mm_add_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256(v, 1));
  s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0x4e));
  s = _mm_add_epi32(s, _mm_shuffle_epi32(s, 0xb1));
  return _mm_cvtsi128_si32(s);
}

struct Avx2Dots {
  __attribute__((target("avx2"))) static void dots(const std::int8_t* p, int chunks,
                                                                  const std::int8_t* xq, const std::int32_t*,
                                                                  bool prefetch,
                                                                  std::int32_t* out) noexcept {
    __m256i acc[kBlockRows];
    for (auto& a : acc) a = _mm256_setzero_si256();
    for (int k = 0; k < chunks; ++k) {
      __m256i x16[4];
      for (int i = 0; i < 4; ++i) {
        x16[i] = _mm256_cvtepi8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(xq + k * kInt8Lanes + 16 * i)));
      }
      if (prefetch) prefetch_chunk(p);
      for (int r = 0; r < kBlockRows; ++r) {
        for (int i = 0; i < 4; ++i) {
          const __m256i w16 =
              _mm256_cvtepi8_epi16(_mm_load_si128(reinterpret_cast<const __m128i*>(p + r * kInt8Lanes + 16 * i)));
          acc[r] = _mm256_add_epi32(acc[r], _mm256_madd_epi16(w16, x16[i]));
        }
      }
      p += kChunkBytes;
    }
    for (int r = 0; r < kBlockRows; ++r) out[r] = sum_lanes(acc[r]);
  }
};

struct AvxVnniDots {
  // (Two accumulators per row, one per half chunk, would need 16 of the 16 ymm registers.)
  __attribute__((target("avx2,avxvnni"))) static void dots(const std::int8_t* p, int chunks, const std::int8_t* xq,
                                                           const std::int32_t* offsets, bool prefetch,
                                                           std::int32_t* out) noexcept {
    const __m256i flip = _mm256_set1_epi8(static_cast<char>(0x80));
    __m256i acc[kBlockRows];
    for (auto& a : acc) a = _mm256_setzero_si256();
    for (int k = 0; k < chunks; ++k) {
      const std::int8_t* xk = xq + k * kInt8Lanes;
      const __m256i x0 = _mm256_xor_si256(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(xk)), flip);
      const __m256i x1 = _mm256_xor_si256(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(xk + 32)), flip);
      if (prefetch) prefetch_chunk(p);
      for (int r = 0; r < kBlockRows; ++r) {
        const auto* wr = reinterpret_cast<const __m256i*>(p + r * kInt8Lanes);
        acc[r] = _mm256_dpbusd_avx_epi32(acc[r], x0, _mm256_load_si256(wr));
        acc[r] = _mm256_dpbusd_avx_epi32(acc[r], x1, _mm256_load_si256(wr + 1));
      }
      p += kChunkBytes;
    }
    for (int r = 0; r < kBlockRows; ++r) out[r] = sum_lanes(acc[r]) - offsets[r];
  }
};

// The 8 rows' lane sums of acc by one shuffle tree (integer sums: any order gives the same
// result), less the rows' offsets, into out[0, 8).
__attribute__((target("avx512f,avx512bw,avx512vnni"), always_inline)) inline void store_row_sums(
    const __m512i (&acc)[kBlockRows], const std::int32_t* offsets, std::int32_t* out) noexcept {
  __m512i t[4];
  for (int i = 0; i < 4; ++i) {
    const __m512i lo = _mm512_shuffle_i64x2(acc[2 * i], acc[2 * i + 1], 0x44);  // [a.256lo | b.256lo]
    const __m512i hi = _mm512_shuffle_i64x2(acc[2 * i], acc[2 * i + 1], 0xee);  // [a.256hi | b.256hi]
    t[i] = _mm512_add_epi32(lo, hi);  // lanes 0-7: row 2i, 8-15: row 2i + 1
  }
  __m512i u[2];
  for (int i = 0; i < 2; ++i) {
    const __m512i lo = _mm512_shuffle_i64x2(t[2 * i], t[2 * i + 1], 0x88);
    const __m512i hi = _mm512_shuffle_i64x2(t[2 * i], t[2 * i + 1], 0xdd);
    u[i] = _mm512_add_epi32(lo, hi);  // 128-bit lane j: 4 partial sums of row 4i + j
  }
  __m512i v = _mm512_add_epi32(_mm512_unpacklo_epi32(u[0], u[1]), _mm512_unpackhi_epi32(u[0], u[1]));
  v = _mm512_add_epi32(_mm512_unpacklo_epi64(v, v), _mm512_unpackhi_epi64(v, v));
  // 128-bit lane j: [row j, row 4 + j, row j, row 4 + j]; rows 0-7 gathered into the low 256 bits.
  const __m512i order = _mm512_setr_epi32(0, 4, 8, 12, 1, 5, 9, 13, 0, 0, 0, 0, 0, 0, 0, 0);
  const __m256i sums = _mm512_castsi512_si256(_mm512_permutexvar_epi32(order, v));
  const __m256i corrected = _mm256_sub_epi32(sums, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(offsets)));
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(out), corrected);
}

struct Avx512VnniDots {
  // One accumulator per row: 8 independent vpdpbusd chains hide its latency (a chunk of 512 bytes
  // needs 8 of them; memory delivers it in many more cycles). Two per row (even/odd chunks) made
  // GCC 12 copy the accumulators around every iteration.
  __attribute__((target("avx512f,avx512bw,avx512vnni"))) static void dots(
      const std::int8_t* p, int chunks, const std::int8_t* xq, const std::int32_t* offsets, bool prefetch,
      std::int32_t* out) noexcept {
    const __m512i flip = _mm512_set1_epi8(static_cast<char>(0x80));
    __m512i acc[kBlockRows];
    for (auto& a : acc) a = _mm512_setzero_si512();
    for (int k = 0; k < chunks; ++k) {
      const __m512i xk = _mm512_xor_si512(_mm512_loadu_si512(xq + k * kInt8Lanes), flip);
      if (prefetch) prefetch_chunk(p);
      for (int r = 0; r < kBlockRows; ++r) acc[r] = _mm512_dpbusd_epi32(acc[r], xk, _mm512_load_si512(p + r * kInt8Lanes));
      p += kChunkBytes;
    }
    store_row_sums(acc, offsets, out);
  }
  // The same for two input vectors at once (batches): each weight line is loaded once, into a
  // register, for both (16 accumulators); the same integers as two dots() calls.
  __attribute__((target("avx512f,avx512bw,avx512vnni"))) static void dots2(
      const std::int8_t* p, int chunks, const std::int8_t* xq0, const std::int8_t* xq1, const std::int32_t* offsets,
      bool prefetch, const std::int8_t* ahead, std::int32_t* out0, std::int32_t* out1) noexcept {
    const __m512i flip = _mm512_set1_epi8(static_cast<char>(0x80));
    __m512i acc0[kBlockRows], acc1[kBlockRows];
    for (int r = 0; r < kBlockRows; ++r) acc0[r] = acc1[r] = _mm512_setzero_si512();
    for (int k = 0; k < chunks; ++k) {
      const __m512i x0 = _mm512_xor_si512(_mm512_loadu_si512(xq0 + k * kInt8Lanes), flip);
      const __m512i x1 = _mm512_xor_si512(_mm512_loadu_si512(xq1 + k * kInt8Lanes), flip);
      if (prefetch) prefetch_chunk(p);
      __builtin_prefetch(ahead + k * 64, 0, 2);  // never faults: past the last block is harmless
      for (int r = 0; r < kBlockRows; ++r) {
        __m512i wr = _mm512_load_si512(p + r * kInt8Lanes);
        asm("" : "+v"(wr));
        acc0[r] = _mm512_dpbusd_epi32(acc0[r], x0, wr);
        acc1[r] = _mm512_dpbusd_epi32(acc1[r], x1, wr);
      }
      p += kChunkBytes;
    }
    store_row_sums(acc0, offsets, out0);
    store_row_sums(acc1, offsets, out1);
  }
};

#endif

// All vectors' products, block by block (each block read from memory once, then from cache). The
// pass over the weights only sums: each block's int32 dot products go to the vector's scratch, and
// the fp32 epilogue runs afterwards over all rows at once (off the stream, and vectorised).
template <class Kernel>
__attribute__((always_inline)) inline void int8_body(const PackedInt8Matrix& w, std::int8_t* const* xqs,
                                                     const float (*sxs)[kMaxInt8Groups], int count, const float* bias,
                                                     float* const* ys) noexcept {
  const std::size_t block_bytes = static_cast<std::size_t>(w.chunks()) * kChunkBytes;
  const std::size_t dots_offset = static_cast<std::size_t>(round_up(w.padded_cols(), 64));
  const int padded_rows = w.padded_rows();
  auto dots_of = [&](int v, int g) {
    return reinterpret_cast<std::int32_t*>(xqs[v] + dots_offset) + static_cast<std::size_t>(g) * padded_rows;
  };
  for (int block = 0; block < w.row_blocks(); ++block) {
    const int row0 = block * kBlockRows;
    const std::int8_t* block_data = w.data() + block * block_bytes;
    int v = 0;
    if constexpr (requires { &Kernel::dots2; }) {  // pairs of vectors share each weight load
      for (; v + 2 <= count; v += 2) {
        for (int g = 0; g < w.group_count(); ++g) {
          const Int8Group& group = w.group(g);
          Kernel::dots2(block_data + static_cast<std::size_t>(group.q_column / kInt8Lanes) * kChunkBytes,
                        group.chunks(), xqs[v] + group.q_column, xqs[v + 1] + group.q_column,
                        w.offset_sums(g) + row0, v == 0,
                        block_data + block_bytes + (static_cast<std::size_t>(v / 2) * w.chunks() + group.q_column / kInt8Lanes) * 64,
                        dots_of(v, g) + row0, dots_of(v + 1, g) + row0);
        }
      }
    }
    for (; v < count; ++v) {
      for (int g = 0; g < w.group_count(); ++g) {
        const Int8Group& group = w.group(g);
        Kernel::dots(block_data + static_cast<std::size_t>(group.q_column / kInt8Lanes) * kChunkBytes, group.chunks(),
                     xqs[v] + group.q_column, w.offset_sums(g) + row0, v == 0, dots_of(v, g) + row0);
      }
    }
  }
  // y[r] = float(dot_0) * (s_w0 * s_x0) [+ float(dot_1) * (s_w1 * s_x1)] + bias, row by row (the
  // same IEEE operations in the same order on every path, vectorised or not).
  const int rows = w.rows();
  for (int v = 0; v < count; ++v) {
    float* __restrict y = ys[v];
    const std::int32_t* __restrict d0 = dots_of(v, 0);
    const float* __restrict s0 = w.scales(0);
    const float sx0 = sxs[v][0];
    if (w.group_count() > 1) {
      const std::int32_t* __restrict d1 = dots_of(v, 1);
      const float* __restrict s1 = w.scales(1);
      const float sx1 = sxs[v][1];
      for (int r = 0; r < rows; ++r) {
        const float a = static_cast<float>(d0[r]) * (s0[r] * sx0);
        const float b = static_cast<float>(d1[r]) * (s1[r] * sx1);
        y[r] = (a + b) + bias[r];
      }
    } else {
      for (int r = 0; r < rows; ++r) y[r] = static_cast<float>(d0[r]) * (s0[r] * sx0) + bias[r];
    }
  }
}

void int8_portable(const PackedInt8Matrix& w, std::int8_t* const* xqs, const float (*sxs)[kMaxInt8Groups],
                   int count, const float* bias, float* const* ys) noexcept {
  int8_body<PortableDots>(w, xqs, sxs, count, bias, ys);
}

#ifdef ROBUSTCAP_HAVE_X86_PATHS
__attribute__((target("avx2"), flatten)) void int8_avx2(const PackedInt8Matrix& w, std::int8_t* const* xqs,
                                               const float (*sxs)[kMaxInt8Groups], int count, const float* bias,
                                               float* const* ys) noexcept {
  int8_body<Avx2Dots>(w, xqs, sxs, count, bias, ys);
}
__attribute__((target("avx2,avxvnni"), flatten)) void int8_avxvnni(const PackedInt8Matrix& w, std::int8_t* const* xqs,
                                                          const float (*sxs)[kMaxInt8Groups], int count,
                                                          const float* bias, float* const* ys) noexcept {
  int8_body<AvxVnniDots>(w, xqs, sxs, count, bias, ys);
}
__attribute__((target("avx512f,avx512bw,avx512vnni"), flatten)) void int8_avx512vnni(
    const PackedInt8Matrix& w, std::int8_t* const* xqs, const float (*sxs)[kMaxInt8Groups], int count,
    const float* bias, float* const* ys) noexcept {
  int8_body<Avx512VnniDots>(w, xqs, sxs, count, bias, ys);
}
#endif

void quantise_groups(const PackedInt8Matrix& w, const float* x, std::int8_t* xq, float (&sx)[kMaxInt8Groups]) noexcept {
  for (int g = 0; g < w.group_count(); ++g) {
    const Int8Group& group = w.group(g);
    sx[g] = quantise_symmetric(x + group.column, group.cols, xq + group.q_column, group.chunks() * kInt8Lanes);
  }
}

}  // namespace

// Cloned per instruction set (ifunc) and written with 16-lane vectors (GCC vectorised neither loop
// of the scalar form: not the max reduction, which it will not reorder without -ffast-math, nor the
// conversions, so all 30 quantisations of a paper-width step ran one float at a time). Every op is
// exact or one IEEE rounding taken lane by lane (|x| by clearing the sign bit, max, one multiply,
// the clamps, the round trick, conversions of integral values), and max is order-independent on
// the non-negative |x|, so every clone and the scalar tail give the bytes of the one-float loop.
__attribute__((target_clones("avx512f", "avx2", "default"))) float quantise_symmetric(const float* x, int n, std::int8_t* q, int padded_n) noexcept {
  typedef float F16 __attribute__((vector_size(64)));
  typedef std::int32_t I16 __attribute__((vector_size(64)));
  typedef std::int8_t B16 __attribute__((vector_size(16)));
  const int vector_end = n / 16 * 16;
  F16 lane_max = {};
  for (int i = 0; i < vector_end; i += 16) {
    I16 bits;
    std::memcpy(&bits, x + i, sizeof(bits));
    bits &= 0x7fffffff;
    F16 a;
    std::memcpy(&a, &bits, sizeof(a));
    lane_max = a > lane_max ? a : lane_max;
  }
  float max_abs = 0.0f;
  for (int j = 0; j < 16; ++j) max_abs = lane_max[j] > max_abs ? lane_max[j] : max_abs;
  for (int i = vector_end; i < n; ++i) {
    const float a = std::fabs(x[i]);
    max_abs = a > max_abs ? a : max_abs;
  }
  // A (near) zero vector quantises to zeros with scale 0 (its products are 0); below 1e-30 the
  // inverse scale could overflow.
  if (!(max_abs >= 1e-30f)) {
    std::memset(q, 0, static_cast<std::size_t>(padded_n));
    return 0.0f;
  }
  const float inverse_scale = 127.0f / max_abs;
  constexpr float kRound = 12582912.0f;  // 1.5 * 2^23: adding it rounds to an integer, half to even
  const F16 scale_v = F16{} + inverse_scale, high = F16{} + 127.0f, low = F16{} - 127.0f, round_v = F16{} + kRound;
  for (int i = 0; i < vector_end; i += 16) {
    F16 v;
    std::memcpy(&v, x + i, sizeof(v));
    v = v * scale_v;
    v = v > high ? high : v;
    v = v < low ? low : v;
    v = (v + round_v) - round_v;
    const B16 b = __builtin_convertvector(__builtin_convertvector(v, I16), B16);
    std::memcpy(q + i, &b, sizeof(b));
  }
  for (int i = vector_end; i < n; ++i) {
    float v = x[i] * inverse_scale;
    v = v > 127.0f ? 127.0f : v;
    v = v < -127.0f ? -127.0f : v;
    v = (v + kRound) - kRound;
    q[i] = static_cast<std::int8_t>(static_cast<int>(v));
  }
  std::memset(q + n, 0, static_cast<std::size_t>(padded_n - n));
  return max_abs / 127.0f;
}

void matvec_batch(KernelPath path, const PackedInt8Matrix& w, const float* const* xs, int count, const float* bias,
                  std::int8_t* const* xqs, float* const* ys) noexcept {
  float sxs[kMaxStepBatchInt8][kMaxInt8Groups];
  // In passes of kMaxStepBatchInt8 vectors (their scales live on the stack).
  for (int first = 0; first < count; first += kMaxStepBatchInt8) {
    const int n = std::min(kMaxStepBatchInt8, count - first);
    for (int k = 0; k < n; ++k) quantise_groups(w, xs[first + k], xqs[first + k], sxs[k]);
    switch (path) {
#ifdef ROBUSTCAP_HAVE_X86_PATHS
      case KernelPath::kAvx512Vnni:
        int8_avx512vnni(w, xqs + first, sxs, n, bias, ys + first);
        break;
      case KernelPath::kAvxVnni:
        int8_avxvnni(w, xqs + first, sxs, n, bias, ys + first);
        break;
      case KernelPath::kAvx512:
      case KernelPath::kAvx2:
        int8_avx2(w, xqs + first, sxs, n, bias, ys + first);
        break;
#endif
      default:
        int8_portable(w, xqs + first, sxs, n, bias, ys + first);
        break;
    }
  }
}

void matvec_batch(const PackedInt8Matrix& w, const float* const* xs, int count, const float* bias,
                  std::int8_t* const* xqs, float* const* ys) noexcept {
  matvec_batch(active_kernel_path(), w, xs, count, bias, xqs, ys);
}

void matvec(KernelPath path, const PackedInt8Matrix& w, const float* x, const float* bias, std::int8_t* xq,
            float* y) noexcept {
  matvec_batch(path, w, &x, 1, bias, &xq, &y);
}

void matvec(const PackedInt8Matrix& w, const float* x, const float* bias, std::int8_t* xq, float* y) noexcept {
  matvec(active_kernel_path(), w, x, bias, xq, y);
}

}  // namespace robustcap::nn::detail
