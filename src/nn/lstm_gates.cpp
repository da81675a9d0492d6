#include "nn/lstm_gates.h"

// Options for this file only:
// - no-trapping-math lets the compiler turn the clamps in exp_approx into vector min/max (we never
//   inspect floating-point exception flags), which is what makes the loop vectorise;
// - fp-contract=off keeps a*b+c as two rounded operations in the AVX2/AVX-512 clones too, so every
//   clone gives the bits of the SSE2 one.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("no-trapping-math", "fp-contract=off")
#elif defined(__clang__)
#pragma clang fp contract(off)
#endif

#include "nn/activations.h"
#include "nn/matvec.h"

namespace robustcap::nn::detail {

namespace {

__attribute__((always_inline)) inline void gates_body(const float* __restrict z, int h, float* __restrict c,
                                                      float* __restrict h_out) noexcept {
  const float* zi = z;
  const float* zf = z + h;
  const float* zg = z + 2 * h;
  const float* zo = z + 3 * h;
  for (int j = 0; j < h; ++j) {
    const float c_new = sigmoid(zf[j]) * c[j] + sigmoid(zi[j]) * tanh_approx(zg[j]);
    c[j] = c_new;
    h_out[j] = sigmoid(zo[j]) * tanh_approx(c_new);
  }
}

void gates_portable(const float* z, int h, float* c, float* h_out) noexcept { gates_body(z, h, c, h_out); }

#if defined(__GNUC__) && defined(__x86_64__)
#define ROBUSTCAP_HAVE_X86_PATHS 1
__attribute__((target("avx2"))) void gates_avx2(const float* z, int h, float* c, float* h_out) noexcept {
  gates_body(z, h, c, h_out);
}
__attribute__((target("avx512f"))) void gates_avx512(const float* z, int h, float* c, float* h_out) noexcept {
  gates_body(z, h, c, h_out);
}
#endif

}  // namespace

void lstm_gates(KernelPath path, const float* z, int h, float* c, float* h_out) noexcept {
  switch (float_kernel_path(path)) {
#ifdef ROBUSTCAP_HAVE_X86_PATHS
    case KernelPath::kAvx512:
      gates_avx512(z, h, c, h_out);
      return;
    case KernelPath::kAvx2:
      gates_avx2(z, h, c, h_out);
      return;
#endif
    default:
      gates_portable(z, h, c, h_out);
      return;
  }
}

void lstm_gates(const float* z, int h, float* c, float* h_out) noexcept { lstm_gates(active_kernel_path(), z, h, c, h_out); }

}  // namespace robustcap::nn::detail
