// Fuzz target: .safetensors weights, copied and in place. Every accepted tensor holds as many
// values as its shape says; every view lies inside the input.
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "io_fuzz.h"
#include "robustcap/io/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  robustcap::fuzz::expect_parse_or_error("safetensors_fuzz", [&] {
    const auto file = robustcap::io::parse_safetensors({data, size}, "fuzz.safetensors");
    for (const auto& [name, t] : file.tensors) {
      if (static_cast<std::int64_t>(t.values.size()) != t.numel()) {
        std::fprintf(stderr, "safetensors_fuzz: %s: %zu values for %lld elements\n", name.c_str(), t.values.size(),
                     static_cast<long long>(t.numel()));
        std::abort();
      }
    }
  });
  // The in-place reader (what MethodWeights::load uses): every view lies inside the input and holds
  // exactly its shape's bytes.
  robustcap::fuzz::expect_parse_or_error("safetensors_fuzz", [&] {
    const auto file = robustcap::io::view_safetensors({data, size}, "fuzz.safetensors");
    for (const auto& [name, v] : file.tensors) {
      const bool inside = v.bytes.empty() || (v.bytes.data() >= data && v.bytes.data() + v.bytes.size() <= data + size);
      if (!inside || v.bytes.size() != static_cast<std::size_t>(v.numel()) * robustcap::io::element_size(v.dtype)) {
        std::fprintf(stderr, "safetensors_fuzz: view %s: %zu bytes for %lld elements, or outside the input\n",
                     name.c_str(), v.bytes.size(), static_cast<long long>(v.numel()));
        std::abort();
      }
      (void)v.to_f32();
    }
  });
  return 0;
}
