#include "robustcap/nn/kernel_path.h"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "robustcap/base/error.h"

namespace robustcap::nn {

namespace {

KernelPath initial_path() noexcept {
  const char* env = std::getenv("ROBUSTCAP_KERNEL");
  return kernel_path_for_setting(env == nullptr ? std::string_view() : std::string_view(env), true);
}

// Read on every matrix-vector product; a relaxed load is as cheap as a plain one.
std::atomic<KernelPath>& active() noexcept {
  static std::atomic<KernelPath> path{initial_path()};
  return path;
}

constexpr KernelPath kAllPaths[] = {KernelPath::kPortable, KernelPath::kAvx2, KernelPath::kAvxVnni, KernelPath::kAvx512,
                                    KernelPath::kAvx512Vnni};

}  // namespace

std::span<const KernelPath> all_kernel_paths() noexcept { return kAllPaths; }

std::string_view to_string(KernelPath path) noexcept {
  switch (path) {
    case KernelPath::kPortable:
      return "portable";
    case KernelPath::kAvx2:
      return "avx2";
    case KernelPath::kAvx512:
      return "avx512";
    case KernelPath::kAvxVnni:
      return "avxvnni";
    case KernelPath::kAvx512Vnni:
      return "avx512vnni";
  }
  return "unknown";
}

std::optional<KernelPath> parse_kernel_path(std::string_view text) noexcept {
  for (auto path : kAllPaths) {
    if (text == to_string(path)) return path;
  }
  return std::nullopt;
}

bool kernel_path_supported(KernelPath path) noexcept {
  switch (path) {
    case KernelPath::kPortable:
      return true;
#if defined(__GNUC__) && defined(__x86_64__)
    // __builtin_cpu_supports also checks that the OS saves the wide registers (XCR0).
    case KernelPath::kAvx2:
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    case KernelPath::kAvx512:
      return __builtin_cpu_supports("avx512f");
    case KernelPath::kAvxVnni:
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("avxvnni");
    case KernelPath::kAvx512Vnni:
      return __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512bw") &&
             __builtin_cpu_supports("avx512vnni") && __builtin_cpu_supports("avx2");
#endif
    default:
      return false;
  }
}

KernelPath best_kernel_path() noexcept {
  if (kernel_path_supported(KernelPath::kAvx512Vnni)) return KernelPath::kAvx512Vnni;
  if (kernel_path_supported(KernelPath::kAvx512)) return KernelPath::kAvx512;
  if (kernel_path_supported(KernelPath::kAvxVnni)) return KernelPath::kAvxVnni;
  if (kernel_path_supported(KernelPath::kAvx2)) return KernelPath::kAvx2;
  return KernelPath::kPortable;
}

KernelPath kernel_path_for_setting(std::string_view setting, bool warn) noexcept {
  const KernelPath best = best_kernel_path();
  if (setting.empty() || setting == "auto") return best;
  const auto wanted = parse_kernel_path(setting);
  if (wanted && kernel_path_supported(*wanted)) return *wanted;
  if (warn) {
    std::fprintf(stderr, "robustcap: ROBUSTCAP_KERNEL=%.*s: expected %s; using %s\n", static_cast<int>(setting.size()),
                 setting.data(), wanted ? "a path this CPU supports" : "portable, avx2, avxvnni, avx512, avx512vnni or auto",
                 to_string(best).data());
  }
  return best;
}

KernelPath active_kernel_path() noexcept { return active().load(std::memory_order_relaxed); }

void set_kernel_path(KernelPath path) {
  if (!kernel_path_supported(path)) {
    throw Error(ErrorKind::kUnsupported, "kernel path " + std::string(to_string(path)) +
                                             ": expected a path this CPU supports (best: " +
                                             std::string(to_string(best_kernel_path())) + ")");
  }
  active().store(path, std::memory_order_relaxed);
}

}  // namespace robustcap::nn
