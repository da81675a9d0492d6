// Fuzz target: .safetensors weights. Every accepted tensor holds as many values as its shape says.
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
  return 0;
}
