#pragma once
// Which matrix-vector kernel the nn runtime uses. Every path computes the same sums in the same
// order (16 lanes per row, one fixed reduction tree, no fused multiply-add; exact int32 sums for
// int8 weights), so results are bit-identical across paths for each weight precision
// (precision.h); only the speed differs.
//
// The two VNNI paths differ from their base only for int8 weights (vpdpbusd dot products); fp32
// and bf16 weights run the base path's kernels there (avxvnni: AVX2's, avx512vnni: AVX-512's). On
// "avx512" (AVX-512F without VNNI) int8 weights run the AVX2 int8 kernel.
//
// The path is chosen once, at the first use: the widest one the CPU supports, unless the
// environment variable ROBUSTCAP_KERNEL names another ("portable", "avx2", "avxvnni", "avx512",
// "avx512vnni"; "auto" or unset = widest). A value that is unknown or not supported by this CPU is
// ignored with one line on stderr, because the per-frame path cannot throw.
#include <cstdint>
#include <optional>
#include <span>
#include <string_view>

namespace robustcap::nn {

enum class KernelPath : std::uint8_t {
  kPortable,  // plain C++ (any compiler, any CPU)
  kAvx2,      // x86-64 AVX2, 256-bit
  kAvx512,    // x86-64 AVX-512F, 512-bit
  kAvxVnni,   // AVX2 + AVX-VNNI (256-bit vpdpbusd for int8 weights)
  kAvx512Vnni,  // AVX-512F + BW + VNNI (512-bit vpdpbusd for int8 weights)
};

// Every path, narrowest first (whether or not this CPU supports it).
std::span<const KernelPath> all_kernel_paths() noexcept;

std::string_view to_string(KernelPath path) noexcept;
// "portable", "avx2", "avx512", "avxvnni", "avx512vnni"; nullopt for anything else.
std::optional<KernelPath> parse_kernel_path(std::string_view text) noexcept;

// Whether this build and this CPU (including OS support for the wide registers) can run `path`.
bool kernel_path_supported(KernelPath path) noexcept;
// The widest supported path (avx512vnni > avx512 > avxvnni > avx2 > portable).
KernelPath best_kernel_path() noexcept;
// The path a setting of ROBUSTCAP_KERNEL selects ("" or "auto": the best); an unknown or
// unsupported setting gives the best path and, if `warn`, one line on stderr.
KernelPath kernel_path_for_setting(std::string_view setting, bool warn = false) noexcept;
// The path every step() uses now.
KernelPath active_kernel_path() noexcept;
// Switches every later step() to `path` (process-wide; meant for tests and benchmarks, not to be
// called while other threads step). Throws robustcap::Error(kUnsupported) if the CPU lacks it.
void set_kernel_path(KernelPath path);

}  // namespace robustcap::nn
