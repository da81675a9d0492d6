// Fuzz target: .npy arrays. An accepted array holds exactly size() * item_size bytes, and
// serialising it and reading that back gives the same array.
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "io_fuzz.h"
#include "robustcap/io/npy.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  robustcap::fuzz::expect_parse_or_error("npy_fuzz", [&] {
    const robustcap::io::NpyArray a = robustcap::io::parse_npy({data, size}, "fuzz.npy");
    if (a.data.size() != a.size() * a.item_size) {
      std::fprintf(stderr, "npy_fuzz: %zu data bytes for %zu elements of %zu bytes\n", a.data.size(), a.size(), a.item_size);
      std::abort();
    }
    const auto bytes = robustcap::io::serialize_npy(a);
    const robustcap::io::NpyArray b = robustcap::io::parse_npy(bytes, "fuzz-again.npy");
    if (b.shape != a.shape || b.dtype != a.dtype || b.item_size != a.item_size || b.data != a.data) {
      std::fprintf(stderr, "npy_fuzz: the serialised array reads back different\n");
      std::abort();
    }
  });
  return 0;
}
