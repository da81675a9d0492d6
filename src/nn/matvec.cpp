// The fp32 and bf16 matrix-vector kernels. One body, compiled three times: plain C++ (portable),
// and with the GCC/Clang vector extension inside functions built for AVX2 and AVX-512F, picked at
// run time, so the library itself needs no -march flag. The bf16 kernels run the same loops with a
// weight load that widens bf16 to fp32 (exact) and a fused multiply-add per product, the same on
// every path. (The int8 kernels are in matvec_int8.cpp.)
#include "nn/matvec.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>

#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#endif

// Bit-identical paths need every product rounded before it is added. GCC contracts a*b+c into an
// FMA by default even in ISO C++ mode whenever the target has FMA (AVX2, AVX-512), which would
// make the wide paths differ from the portable one; switch contraction off for this file.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("fp-contract=off")
#elif defined(__clang__)
#pragma clang fp contract(off)
#endif
// GCC 12 warns inside its own AVX-512 intrinsics (the self-initialised "undefined" vectors), a
// false positive (as in matvec_int8.cpp).
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

namespace robustcap::nn::detail {

namespace {

// Software prefetch: one prefetch per 4 KB page of weights, 32 KB (8 pages) ahead; the hardware
// prefetchers fetch the lines between but stop at page boundaries, which the prefetch opens ahead
// of them. Measured on the development machine (AMD EPYC Zen 5, 1 thread, 8-52 MB matrices, against
// the same read pattern in a plain read-sum): no software prefetch ~1.2-1.4x the floor, one per
// cache line ~1.5x (the prefetches crowd the miss queue the hardware stream already fills), one
// per chunk (512 B) ~1.1x, one per page ~1.0x. Prefetching past the end of a matrix is harmless
// (a prefetch never faults). ROBUSTCAP_NN_PREFETCH_FLOATS=0 at compile time switches it off (for
// A/B measurements).
#ifndef ROBUSTCAP_NN_PREFETCH_FLOATS
#define ROBUSTCAP_NN_PREFETCH_FLOATS 8192
#endif
constexpr int kPrefetchFloats = ROBUSTCAP_NN_PREFETCH_FLOATS;
constexpr std::uintptr_t kPageBytes = 4096;
static_assert(kPageBytes % (kBlockRows * kLanes * sizeof(float)) == 0);

// Called once per chunk at its start `p` (T: float or bf16 weights); prefetches for the chunk that
// begins a page, the same number of bytes ahead for either.
template <class T>
inline void prefetch_chunk(const T* p) noexcept {
#if defined(__GNUC__)
  constexpr std::uintptr_t kChunkBytes = kBlockRows * kLanes * sizeof(T);
  if constexpr (kPrefetchFloats > 0) {
    if ((reinterpret_cast<std::uintptr_t>(p) & (kPageBytes - 1)) < kChunkBytes) {
      __builtin_prefetch(reinterpret_cast<const char*>(p) + kPrefetchFloats * sizeof(float), 0, 3);
    }
  }
#else
  (void)p;
#endif
}



// Prefetches for the block after the current one (the batch kernels) may point past the end of a
// matrix: harmless, a prefetch never faults, but pointer arithmetic past the end is undefined, so
// those addresses are integers.
inline std::uintptr_t address_at(const void* base, std::size_t bytes) noexcept {
  return reinterpret_cast<std::uintptr_t>(base) + bytes;
}
inline void prefetch_address(std::uintptr_t address) noexcept {
#if defined(__GNUC__)
  __builtin_prefetch(reinterpret_cast<const void*>(address), 0, 2);
#else
  (void)address;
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

// bf16: the fp32 loops above over chunk pairs (low halves: chunk 2m, high halves: chunk 2m + 1),
// each product fused with its addition (acc = fma(w, x, acc), one rounding), in the same order on
// every path. (Fused because the step is then at its memory floor: with a rounded product and a
// separate add, the twice as many instructions per byte as fp32 kept the bf16 step at ~1.25x the
// floor of its bytes, against ~1.07x fused; the fp32 kernels keep separate products, the
// authors' bits.)
inline float bf16_low(std::uint32_t word) noexcept { return std::bit_cast<float>(word << 16); }
inline float bf16_high(std::uint32_t word) noexcept { return std::bit_cast<float>(word & 0xffff0000u); }

void bf16_block_portable(const PackedBf16Matrix& w, int block, const float* x, bool prefetch,
                         float (&acc)[kBlockRows][kLanes]) noexcept {
  const int chunks = w.chunks();
  const std::uint32_t* p = w.data() + static_cast<std::size_t>(block) * w.chunk_pairs() * kBlockRows * kLanes;
  for (int k = 0; k < chunks; k += 2) {
    const float* xk = x + k * kLanes;
    if (prefetch) prefetch_chunk(p);
    for (int r = 0; r < kBlockRows; ++r) {
      for (int j = 0; j < kLanes; ++j) acc[r][j] = std::fma(bf16_low(p[r * kLanes + j]), xk[j], acc[r][j]);
    }
    if (k + 1 < chunks) {
      for (int r = 0; r < kBlockRows; ++r) {
        for (int j = 0; j < kLanes; ++j) {
          acc[r][j] = std::fma(bf16_high(p[r * kLanes + j]), xk[kLanes + j], acc[r][j]);
        }
      }
    }
    p += kBlockRows * kLanes;
  }
}

void matvec_portable(const PackedBf16Matrix& w, const float* x, const float* bias, float* y) noexcept {
  for (int block = 0; block < w.row_blocks(); ++block) {
    float acc[kBlockRows][kLanes] = {};
    bf16_block_portable(w, block, x, true, acc);
    const int row0 = block * kBlockRows;
    const int n = std::min(kBlockRows, w.rows() - row0);
    for (int r = 0; r < n; ++r) y[row0 + r] = reduce_lanes(acc[r]) + bias[row0 + r];
  }
}

void matvec_batch_portable(const PackedBf16Matrix& w, const float* const* xs, int count, const float* bias,
                           float* const* ys) noexcept {
  for (int block = 0; block < w.row_blocks(); ++block) {
    const int row0 = block * kBlockRows;
    const int n = std::min(kBlockRows, w.rows() - row0);
    for (int v = 0; v < count; ++v) {
      float acc[kBlockRows][kLanes] = {};
      bf16_block_portable(w, block, xs[v], v == 0, acc);
      for (int r = 0; r < n; ++r) ys[v][row0 + r] = reduce_lanes(acc[r]) + bias[row0 + r];
    }
  }
}

#if defined(__GNUC__) && defined(__x86_64__)
#define ROBUSTCAP_HAVE_X86_PATHS 1

// The 16 lanes of one chunk row, in the widest registers a target has: one zmm (Zmm16) or a pair
// of ymm (Ymm16; GCC's 64-byte vector on AVX2 compiles to poor code, and 8 rows x 16 lanes need
// all 16 ymm registers, so the pair is explicit). Both do the same lane-wise float operations, so
// the same bits as the portable path.
typedef float V16 __attribute__((vector_size(64)));
typedef float V8 __attribute__((vector_size(32)));

struct Zmm16 {
  V16 v;
  __attribute__((always_inline)) static Zmm16 zero() noexcept { return {V16{}}; }
  __attribute__((always_inline)) static Zmm16 load(const float* p) noexcept {  // p need not be aligned
    Zmm16 r;
    std::memcpy(&r.v, p, sizeof(r.v));
    return r;
  }
  __attribute__((always_inline)) void add_product(const Zmm16& w, const Zmm16& x) noexcept { v += w.v * x.v; }
};

struct Ymm16 {
  V8 lo, hi;
  __attribute__((always_inline)) static Ymm16 zero() noexcept { return {V8{}, V8{}}; }
  __attribute__((always_inline)) static Ymm16 load(const float* p) noexcept {
    Ymm16 r;
    std::memcpy(&r.lo, p, sizeof(r.lo));
    std::memcpy(&r.hi, p + 8, sizeof(r.hi));
    return r;
  }
  __attribute__((always_inline)) void add_product(const Ymm16& w, const Ymm16& x) noexcept {
    lo += w.lo * x.lo;
    hi += w.hi * x.hi;
  }
};

// __builtin_shufflevector (GCC >= 12 and clang) with the lane lists of each step: LO picks lane j
// of each group, HI lane j + w, from the concatenation of the two operands.
#define ROBUSTCAP_Y_LO4 0, 1, 2, 3, 8, 9, 10, 11
#define ROBUSTCAP_Y_HI4 4, 5, 6, 7, 12, 13, 14, 15
#define ROBUSTCAP_Y_LO2 0, 1, 4, 5, 8, 9, 12, 13
#define ROBUSTCAP_Y_HI2 2, 3, 6, 7, 10, 11, 14, 15
#define ROBUSTCAP_Y_EVEN 0, 2, 4, 6, 8, 10, 12, 14
#define ROBUSTCAP_Y_ODD 1, 3, 5, 7, 9, 11, 13, 15
#define ROBUSTCAP_Z_LO8 0, 1, 2, 3, 4, 5, 6, 7, 16, 17, 18, 19, 20, 21, 22, 23
#define ROBUSTCAP_Z_HI8 8, 9, 10, 11, 12, 13, 14, 15, 24, 25, 26, 27, 28, 29, 30, 31
#define ROBUSTCAP_Z_LO4 0, 1, 2, 3, 8, 9, 10, 11, 16, 17, 18, 19, 24, 25, 26, 27
#define ROBUSTCAP_Z_HI4 4, 5, 6, 7, 12, 13, 14, 15, 20, 21, 22, 23, 28, 29, 30, 31
#define ROBUSTCAP_Z_LO2 0, 1, 4, 5, 8, 9, 12, 13, 16, 17, 20, 21, 24, 25, 28, 29
#define ROBUSTCAP_Z_HI2 2, 3, 6, 7, 10, 11, 14, 15, 18, 19, 22, 23, 26, 27, 30, 31
#define ROBUSTCAP_Z_EVEN 0, 2, 4, 6, 8, 10, 12, 14, 0, 2, 4, 6, 8, 10, 12, 14
#define ROBUSTCAP_Z_ODD 1, 3, 5, 7, 9, 11, 13, 15, 1, 3, 5, 7, 9, 11, 13, 15
#define ROBUSTCAP_PAIR_SUM(a, b, LO, HI) (__builtin_shufflevector(a, b, LO) + __builtin_shufflevector(a, b, HI))

// reduce_lanes() of the 8 rows of a block at once: the same additions of the same pairs (lane j
// with lane j + w, for w = 8, 4, 2, 1), so the same bits, in shuffle-and-add steps instead of
// 8 x 15 scalar adds. sums[r] is row r's sum (r < 8). (Results go through memory, not a vector
// return value, so that no function outside the target-specific callers returns a vector.)
static_assert(kBlockRows == 8 && kLanes == 16, "block_sums() is written for 8 x 16 blocks");

// The steps w = 4, 2, 1 on s[r] = 8 lanes of row r (after w = 8).
__attribute__((always_inline)) inline void block_sums_8(const V8* s, float (&sums)[kLanes]) noexcept {
  const V8 s01 = ROBUSTCAP_PAIR_SUM(s[0], s[1], ROBUSTCAP_Y_LO4, ROBUSTCAP_Y_HI4);
  const V8 s23 = ROBUSTCAP_PAIR_SUM(s[2], s[3], ROBUSTCAP_Y_LO4, ROBUSTCAP_Y_HI4);
  const V8 s45 = ROBUSTCAP_PAIR_SUM(s[4], s[5], ROBUSTCAP_Y_LO4, ROBUSTCAP_Y_HI4);
  const V8 s67 = ROBUSTCAP_PAIR_SUM(s[6], s[7], ROBUSTCAP_Y_LO4, ROBUSTCAP_Y_HI4);
  const V8 t0 = ROBUSTCAP_PAIR_SUM(s01, s23, ROBUSTCAP_Y_LO2, ROBUSTCAP_Y_HI2);
  const V8 t1 = ROBUSTCAP_PAIR_SUM(s45, s67, ROBUSTCAP_Y_LO2, ROBUSTCAP_Y_HI2);
  const V8 u = ROBUSTCAP_PAIR_SUM(t0, t1, ROBUSTCAP_Y_EVEN, ROBUSTCAP_Y_ODD);
  std::memcpy(sums, &u, sizeof(u));
}

__attribute__((always_inline)) inline void block_sums(const Ymm16* acc, float (&sums)[kLanes]) noexcept {
  V8 s[kBlockRows];
  for (int r = 0; r < kBlockRows; ++r) s[r] = acc[r].lo + acc[r].hi;  // w = 8
  block_sums_8(s, sums);
}

__attribute__((always_inline)) inline void block_sums(const Zmm16* acc, float (&sums)[kLanes]) noexcept {
  // w = 8: rows (2i, 2i + 1), 8 lanes each.
  const V16 s01 = ROBUSTCAP_PAIR_SUM(acc[0].v, acc[1].v, ROBUSTCAP_Z_LO8, ROBUSTCAP_Z_HI8);
  const V16 s23 = ROBUSTCAP_PAIR_SUM(acc[2].v, acc[3].v, ROBUSTCAP_Z_LO8, ROBUSTCAP_Z_HI8);
  const V16 s45 = ROBUSTCAP_PAIR_SUM(acc[4].v, acc[5].v, ROBUSTCAP_Z_LO8, ROBUSTCAP_Z_HI8);
  const V16 s67 = ROBUSTCAP_PAIR_SUM(acc[6].v, acc[7].v, ROBUSTCAP_Z_LO8, ROBUSTCAP_Z_HI8);
  // w = 4: rows 0-3 and 4-7, 4 lanes each.
  const V16 t0 = ROBUSTCAP_PAIR_SUM(s01, s23, ROBUSTCAP_Z_LO4, ROBUSTCAP_Z_HI4);
  const V16 t1 = ROBUSTCAP_PAIR_SUM(s45, s67, ROBUSTCAP_Z_LO4, ROBUSTCAP_Z_HI4);
  // w = 2: rows 0-7, 2 lanes each.
  const V16 u = ROBUSTCAP_PAIR_SUM(t0, t1, ROBUSTCAP_Z_LO2, ROBUSTCAP_Z_HI2);
  // w = 1: one lane per row.
  const V16 v = ROBUSTCAP_PAIR_SUM(u, u, ROBUSTCAP_Z_EVEN, ROBUSTCAP_Z_ODD);
  std::memcpy(sums, &v, sizeof(sums));
}

// y[row0 + r] = row r's sum + bias, for the n <= 8 real rows of the block.
template <class Vec>
__attribute__((always_inline)) inline void store_block(const Vec* acc, const float* bias, int row0, int n,
                                                       float* y) noexcept {
  float sums[kLanes];
  block_sums(acc, sums);
  for (int r = 0; r < n; ++r) y[row0 + r] = sums[r] + bias[row0 + r];
}

// The accumulators of one row block for kGroup input vectors: acc[g][r] holds the 16 lane sums of
// row r times xs[g] (kGroup * kBlockRows accumulators must fit the register file: 2 for AVX-512's
// 32 zmm, 1 for AVX2's 16 ymm pairs).
template <class Vec, int kGroup>
__attribute__((always_inline)) inline void block_products(const PackedMatrix& w, int block, const float* const* xs,
                                                          Vec (&acc)[kGroup][kBlockRows]) noexcept {
  const int chunks = w.chunks();
  const float* p = w.data() + static_cast<std::size_t>(block) * chunks * kBlockRows * kLanes;
  for (int g = 0; g < kGroup; ++g) {
    for (int r = 0; r < kBlockRows; ++r) acc[g][r] = Vec::zero();
  }
  for (int k = 0; k < chunks; ++k) {
    Vec xk[kGroup];
    for (int g = 0; g < kGroup; ++g) xk[g] = Vec::load(xs[g] + k * kLanes);  // in L1
    prefetch_chunk(p);
    for (int r = 0; r < kBlockRows; ++r) {
      const Vec wr = Vec::load(p + r * kLanes);
      for (int g = 0; g < kGroup; ++g) acc[g][r].add_product(wr, xk[g]);
    }
    p += kBlockRows * kLanes;
  }
}

// bf16: chunk pairs, each row's line loaded once and widened into its two chunks; per accumulator
// the fused products of chunk 2m and then 2m + 1, as in bf16_block_portable. The fused multiply-add
// is an intrinsic, so these are target-specific (they are inlined only into the bf16 kernels of
// their target, below). The empty asm keeps the line in one register: without it GCC loads it
// twice, once per use, which cost ~10% of the bf16 step.
template <int kGroup>
__attribute__((target("avx512f"), always_inline)) inline void bf16_products_avx512(
    const PackedBf16Matrix& w, int block, const float* const* xs, Zmm16 (&acc)[kGroup][kBlockRows],
    std::uintptr_t ahead = 0) noexcept {
  const __m512i high_mask = _mm512_set1_epi32(static_cast<int>(0xffff0000u));
  const int chunks = w.chunks();
  const std::uint32_t* p = w.data() + static_cast<std::size_t>(block) * w.chunk_pairs() * kBlockRows * kLanes;
  __m512 a[kGroup][kBlockRows];
  for (int g = 0; g < kGroup; ++g) {
    for (int r = 0; r < kBlockRows; ++r) a[g][r] = _mm512_setzero_ps();
  }
  int k = 0;
  for (; k + 2 <= chunks; k += 2) {
    __m512 x0[kGroup], x1[kGroup];
    for (int g = 0; g < kGroup; ++g) {
      x0[g] = _mm512_loadu_ps(xs[g] + k * kLanes);
      x1[g] = _mm512_loadu_ps(xs[g] + (k + 1) * kLanes);
    }
    prefetch_chunk(p);
    if (ahead != 0) {  // batches: a line of the next block
      prefetch_address(ahead);
      ahead += kLanes * sizeof(std::uint32_t);
    }
    for (int r = 0; r < kBlockRows; ++r) {
      __m512i words = _mm512_loadu_si512(p + r * kLanes);
      asm("" : "+v"(words));
      const __m512 lo = _mm512_castsi512_ps(_mm512_slli_epi32(words, 16));
      const __m512 hi = _mm512_castsi512_ps(_mm512_and_si512(words, high_mask));
      for (int g = 0; g < kGroup; ++g) {
        a[g][r] = _mm512_fmadd_ps(lo, x0[g], a[g][r]);
        a[g][r] = _mm512_fmadd_ps(hi, x1[g], a[g][r]);
      }
    }
    p += kBlockRows * kLanes;
  }
  if (k < chunks) {  // an odd last chunk: low halves only
    prefetch_chunk(p);
    for (int r = 0; r < kBlockRows; ++r) {
      const __m512 lo = _mm512_castsi512_ps(_mm512_slli_epi32(_mm512_loadu_si512(p + r * kLanes), 16));
      for (int g = 0; g < kGroup; ++g) a[g][r] = _mm512_fmadd_ps(lo, _mm512_loadu_ps(xs[g] + k * kLanes), a[g][r]);
    }
  }
  for (int g = 0; g < kGroup; ++g) {
    for (int r = 0; r < kBlockRows; ++r) acc[g][r].v = (V16)a[g][r];
  }
}

template <int kGroup>
__attribute__((target("avx2,fma"), always_inline)) inline void bf16_products_avx2(
    const PackedBf16Matrix& w, int block, const float* const* xs, Ymm16 (&acc)[kGroup][kBlockRows],
    std::uintptr_t ahead = 0) noexcept {
  const __m256i high_mask = _mm256_set1_epi32(static_cast<int>(0xffff0000u));
  const int chunks = w.chunks();
  const std::uint32_t* p = w.data() + static_cast<std::size_t>(block) * w.chunk_pairs() * kBlockRows * kLanes;
  __m256 a[kGroup][kBlockRows][2];
  for (int g = 0; g < kGroup; ++g) {
    for (int r = 0; r < kBlockRows; ++r) a[g][r][0] = a[g][r][1] = _mm256_setzero_ps();
  }
  int k = 0;
  for (; k + 2 <= chunks; k += 2) {
    __m256 x0[kGroup][2], x1[kGroup][2];
    for (int g = 0; g < kGroup; ++g) {
      for (int h = 0; h < 2; ++h) {
        x0[g][h] = _mm256_loadu_ps(xs[g] + k * kLanes + 8 * h);
        x1[g][h] = _mm256_loadu_ps(xs[g] + (k + 1) * kLanes + 8 * h);
      }
    }
    prefetch_chunk(p);
    if (ahead != 0) {  // batches: a line of the next block
      prefetch_address(ahead);
      ahead += kLanes * sizeof(std::uint32_t);
    }
    for (int r = 0; r < kBlockRows; ++r) {
      for (int h = 0; h < 2; ++h) {
        __m256i words = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p + r * kLanes + 8 * h));
        asm("" : "+v"(words));
        const __m256 lo = _mm256_castsi256_ps(_mm256_slli_epi32(words, 16));
        const __m256 hi = _mm256_castsi256_ps(_mm256_and_si256(words, high_mask));
        for (int g = 0; g < kGroup; ++g) {
          a[g][r][h] = _mm256_fmadd_ps(lo, x0[g][h], a[g][r][h]);
          a[g][r][h] = _mm256_fmadd_ps(hi, x1[g][h], a[g][r][h]);
        }
      }
    }
    p += kBlockRows * kLanes;
  }
  if (k < chunks) {  // an odd last chunk: low halves only
    prefetch_chunk(p);
    for (int r = 0; r < kBlockRows; ++r) {
      for (int h = 0; h < 2; ++h) {
        const __m256i words = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p + r * kLanes + 8 * h));
        const __m256 lo = _mm256_castsi256_ps(_mm256_slli_epi32(words, 16));
        for (int g = 0; g < kGroup; ++g) {
          a[g][r][h] = _mm256_fmadd_ps(lo, _mm256_loadu_ps(xs[g] + k * kLanes + 8 * h), a[g][r][h]);
        }
      }
    }
  }
  for (int g = 0; g < kGroup; ++g) {
    for (int r = 0; r < kBlockRows; ++r) {
      acc[g][r].lo = (V8)a[g][r][0];
      acc[g][r].hi = (V8)a[g][r][1];
    }
  }
}

// Inlined into each target-specific caller.
template <class Vec, class Matrix>
__attribute__((always_inline)) inline void matvec_vector_body(const Matrix& w, const float* x,
                                                              const float* bias, float* y) noexcept {
  for (int block = 0; block < w.row_blocks(); ++block) {
    Vec acc[1][kBlockRows];
    block_products<Vec, 1>(w, block, &x, acc);
    const int row0 = block * kBlockRows;
    store_block(acc[0], bias, row0, std::min(kBlockRows, w.rows() - row0), y);
  }
}

// The batch kernels' walk over a block. Per row block, vectors in groups of kGroup share each
// weight load (the line is loaded once and kept in a register: GCC would otherwise fold it into
// each group member's multiply as a memory operand and load it kGroup times). Two measures keep
// the block's reuse in the L1 cache and its first read off the critical path:
// - Column segments. A block of a wide matrix (8 rows x 2560 columns = 80 KB at the paper's
//   rnn4) does not fit the L1 data cache (48 KB on Zen 5) beside the inputs, so each group's pass
//   over the whole block would read it again from L2. The block is walked in segments of at most
//   about kSegmentChunks chunks (24 KB), every group over a segment before the next segment; a
//   group's accumulators wait in `held` between segments. Each accumulator still adds the same
//   products in column order, so the bits are those of matvec().
// - The next block ahead. Each chunk step of group pass g also prefetches line g * chunks + k of
//   the next block into L2, so with a full window of kHeldVectors (8 passes of 2) the whole next
//   block is on its way while this one is computed (without it, each block's first pass waits on
//   memory). More vectors than a window go through the same block in further windows before the
//   next block, so a block is read from memory once for all of them.
// Measured on the development machine (Zen 5, 1 thread, 16 vectors, matrices of 67-105 MB, bits
// unchanged): 42-53 GMAC/s before, 54-67 after (2048-5120 rows, 1024-2560 columns).
inline constexpr int kSegmentChunks = 48;
inline constexpr int kHeldVectors = 16;  // vectors whose accumulators wait between segments

// Chunks per segment for a block of `chunks`: one segment up to 1.5 kSegmentChunks, otherwise
// equal segments of at most about kSegmentChunks.
constexpr int segment_chunks(int chunks) noexcept {
  if (chunks <= kSegmentChunks * 3 / 2) return chunks;
  const int segments = (chunks + kSegmentChunks - 1) / kSegmentChunks;
  return (chunks + segments - 1) / segments;
}

__attribute__((always_inline)) inline void keep_in_register(Zmm16& w) noexcept { asm("" : "+v"(w.v)); }
__attribute__((always_inline)) inline void keep_in_register(Ymm16& w) noexcept {
  asm("" : "+v"(w.lo));
  asm("" : "+v"(w.hi));
}

// Adds the products of chunks [k0, k1) of `block` for kGroup vectors to acc; `ahead` walks lines
// of the next block (one prefetch per chunk).
template <class Vec, int kGroup>
__attribute__((always_inline)) inline void segment_products(const PackedMatrix& w, int block, int k0, int k1,
                                                            const float* const* xs, std::uintptr_t ahead,
                                                            Vec (&acc)[kGroup][kBlockRows]) noexcept {
  const float* p = w.data() + (static_cast<std::size_t>(block) * w.chunks() + k0) * kBlockRows * kLanes;
  for (int k = k0; k < k1; ++k) {
    Vec xk[kGroup];
    for (int g = 0; g < kGroup; ++g) xk[g] = Vec::load(xs[g] + k * kLanes);  // in L1
    prefetch_chunk(p);
    prefetch_address(ahead);
    ahead += kLanes * sizeof(float);
    for (int r = 0; r < kBlockRows; ++r) {
      Vec wr = Vec::load(p + r * kLanes);
      keep_in_register(wr);
      for (int g = 0; g < kGroup; ++g) acc[g][r].add_product(wr, xk[g]);
    }
    p += kBlockRows * kLanes;
  }
}

// The pass of kSize vectors from v over chunks [k0, k1) of a block: starts from zero or from
// `held` (slot = v's place in its window), ends in `held` or, after the last segment, in ys.
struct SegmentPass {
  int block, k0, k1, chunks, row0, rows, slot;
  std::uintptr_t ahead;  // the next block's line for this pass's first chunk (address_at)
};

template <class Vec, int kSize>
__attribute__((always_inline)) inline void segment_pass(const PackedMatrix& w, const SegmentPass& s,
                                                        const float* const* xs, const float* bias, float* const* ys,
                                                        Vec (&held)[kHeldVectors][kBlockRows]) noexcept {
  Vec acc[kSize][kBlockRows];
  for (int g = 0; g < kSize; ++g) {
    for (int r = 0; r < kBlockRows; ++r) acc[g][r] = s.k0 == 0 ? Vec::zero() : held[s.slot + g][r];
  }
  segment_products<Vec, kSize>(w, s.block, s.k0, s.k1, xs, s.ahead, acc);
  for (int g = 0; g < kSize; ++g) {
    if (s.k1 < s.chunks) {
      for (int r = 0; r < kBlockRows; ++r) held[s.slot + g][r] = acc[g][r];
    } else {
      store_block(acc[g], bias, s.row0, s.rows, ys[g]);
    }
  }
}

// Vectors [v0, v1) (at most kHeldVectors) against one row block, segment by segment.
template <class Vec, int kGroup>
__attribute__((always_inline)) inline void batch_block(const PackedMatrix& w, int block, const float* const* xs,
                                                       int v0, int v1, const float* bias,
                                                       float* const* ys) noexcept {
  const int chunks = w.chunks();
  const int step = segment_chunks(chunks);
  const std::size_t block_floats = static_cast<std::size_t>(chunks) * kBlockRows * kLanes;
  const std::uintptr_t next_block = address_at(w.data(), (block + 1) * block_floats * sizeof(float));
  Vec held[kHeldVectors][kBlockRows];
  for (int k0 = 0; k0 < chunks; k0 += step) {
    SegmentPass s{block, k0, std::min(chunks, k0 + step), chunks, block * kBlockRows,
                  std::min(kBlockRows, w.rows() - block * kBlockRows), 0, 0};
    int v = v0;
    for (; v + kGroup <= v1; v += kGroup) {
      s.slot = v - v0;
      s.ahead = next_block + (static_cast<std::size_t>(s.slot / kGroup) * chunks + k0) * kLanes * sizeof(float);
      segment_pass<Vec, kGroup>(w, s, xs + v, bias, ys + v, held);
    }
    for (; v < v1; ++v) {
      s.slot = v - v0;
      s.ahead = next_block + (static_cast<std::size_t>(s.slot / kGroup) * chunks + k0) * kLanes * sizeof(float);
      segment_pass<Vec, 1>(w, s, xs + v, bias, ys + v, held);
    }
  }
}

template <class Vec, int kGroup, class Matrix>
__attribute__((always_inline)) inline void matvec_batch_body(const Matrix& w, const float* const* xs, int count,
                                                             const float* bias, float* const* ys) noexcept {
  // Windows of kHeldVectors inside the block loop: each block is read from memory once for all.
  for (int block = 0; block < w.row_blocks(); ++block) {
    for (int v0 = 0; v0 < count; v0 += kHeldVectors) {
      batch_block<Vec, kGroup>(w, block, xs, v0, std::min(count, v0 + kHeldVectors), bias, ys);
    }
  }
}

#define ROBUSTCAP_DEFINE_X86_KERNELS(Matrix)                                                                    \
  __attribute__((target("avx2"))) void matvec_batch_avx2(const Matrix& w, const float* const* xs, int count,       \
                                                         const float* bias, float* const* ys) noexcept {          \
    matvec_batch_body<Ymm16, 1>(w, xs, count, bias, ys);                                                          \
  }                                                                                                               \
  __attribute__((target("avx512f"))) void matvec_batch_avx512(const Matrix& w, const float* const* xs, int count, \
                                                              const float* bias, float* const* ys) noexcept {     \
    matvec_batch_body<Zmm16, 2>(w, xs, count, bias, ys);                                                          \
  }                                                                                                               \
  __attribute__((target("avx2"))) void matvec_avx2(const Matrix& w, const float* x, const float* bias,             \
                                                   float* y) noexcept {                                           \
    matvec_vector_body<Ymm16>(w, x, bias, y);                                                                     \
  }                                                                                                               \
  __attribute__((target("avx512f"))) void matvec_avx512(const Matrix& w, const float* x, const float* bias,        \
                                                        float* y) noexcept {                                      \
    matvec_vector_body<Zmm16>(w, x, bias, y);                                                                     \
  }

// One overload set per weight type (target attributes and templates do not mix well in GCC).
ROBUSTCAP_DEFINE_X86_KERNELS(PackedMatrix)
#undef ROBUSTCAP_DEFINE_X86_KERNELS

// The bf16 kernels: the bodies above with their target's fused products; per row block, vectors in
// groups of kGroup share each weight load.
#define ROBUSTCAP_DEFINE_BF16_KERNELS(SUFFIX, TARGET, Vec, kGroup)                                               \
  __attribute__((target(TARGET))) void matvec_##SUFFIX(const PackedBf16Matrix& w, const float* x,                  \
                                                       const float* bias, float* y) noexcept {                     \
    for (int block = 0; block < w.row_blocks(); ++block) {                                                        \
      Vec acc[1][kBlockRows];                                                                                     \
      bf16_products_##SUFFIX<1>(w, block, &x, acc);                                                               \
      const int row0 = block * kBlockRows;                                                                        \
      store_block(acc[0], bias, row0, std::min(kBlockRows, w.rows() - row0), y);                                  \
    }                                                                                                             \
  }                                                                                                               \
  __attribute__((target(TARGET))) void matvec_batch_##SUFFIX(const PackedBf16Matrix& w, const float* const* xs,    \
                                                             int count, const float* bias,                         \
                                                             float* const* ys) noexcept {                          \
    for (int block = 0; block < w.row_blocks(); ++block) {                                                        \
      const int row0 = block * kBlockRows;                                                                        \
      const int n = std::min(kBlockRows, w.rows() - row0);                                                        \
      int v = 0;                                                                                                  \
      const std::size_t line_bytes = kLanes * sizeof(std::uint32_t);                                             \
      const std::uintptr_t next_block =                                                                           \
          address_at(w.data(), static_cast<std::size_t>(block + 1) * w.chunk_pairs() * kBlockRows * line_bytes); \
      for (; v + (kGroup) <= count; v += (kGroup)) {                                                              \
        Vec acc[kGroup][kBlockRows];                                                                              \
        bf16_products_##SUFFIX<kGroup>(w, block, xs + v, acc,                                                     \
                                       next_block + static_cast<std::size_t>(v / (kGroup)) * w.chunk_pairs() * line_bytes); \
        for (int g = 0; g < (kGroup); ++g) store_block(acc[g], bias, row0, n, ys[v + g]);                         \
      }                                                                                                           \
      for (; v < count; ++v) {                                                                                    \
        Vec acc[1][kBlockRows];                                                                                   \
        bf16_products_##SUFFIX<1>(w, block, xs + v, acc);                                                         \
        store_block(acc[0], bias, row0, n, ys[v]);                                                                \
      }                                                                                                           \
    }                                                                                                             \
  }
ROBUSTCAP_DEFINE_BF16_KERNELS(avx512, "avx512f", Zmm16, 2)
ROBUSTCAP_DEFINE_BF16_KERNELS(avx2, "avx2,fma", Ymm16, 1)
#undef ROBUSTCAP_DEFINE_BF16_KERNELS
#endif

}  // namespace

namespace {

template <class Matrix>
void matvec_dispatch(KernelPath path, const Matrix& w, const float* x, const float* bias, float* y) noexcept {
  switch (float_kernel_path(path)) {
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

template <class Matrix>
void matvec_batch_dispatch(KernelPath path, const Matrix& w, const float* const* xs, int count, const float* bias,
                           float* const* ys) noexcept {
  switch (float_kernel_path(path)) {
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

}  // namespace

void matvec(KernelPath path, const PackedMatrix& w, const float* x, const float* bias, float* y) noexcept {
  matvec_dispatch(path, w, x, bias, y);
}

void matvec_batch(KernelPath path, const PackedMatrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept {
  matvec_batch_dispatch(path, w, xs, count, bias, ys);
}

void matvec_batch(const PackedMatrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept {
  matvec_batch(active_kernel_path(), w, xs, count, bias, ys);
}

void matvec(const PackedMatrix& w, const float* x, const float* bias, float* y) noexcept {
  matvec(active_kernel_path(), w, x, bias, y);
}

void matvec(KernelPath path, const PackedBf16Matrix& w, const float* x, const float* bias, float* y) noexcept {
  matvec_dispatch(path, w, x, bias, y);
}

void matvec_batch(KernelPath path, const PackedBf16Matrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept {
  matvec_batch_dispatch(path, w, xs, count, bias, ys);
}

void matvec_batch(const PackedBf16Matrix& w, const float* const* xs, int count, const float* bias,
                  float* const* ys) noexcept {
  matvec_batch(active_kernel_path(), w, xs, count, bias, ys);
}

void matvec(const PackedBf16Matrix& w, const float* x, const float* bias, float* y) noexcept {
  matvec(active_kernel_path(), w, x, bias, y);
}

}  // namespace robustcap::nn::detail
