// Fuzz target: .npz archives (zip, stored or deflated, zip64) of .npy arrays.
#include <cstdint>

#include "io_fuzz.h"
#include "robustcap/io/npy.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  robustcap::fuzz::expect_parse_or_error("npz_fuzz", [&] { (void)robustcap::io::parse_npz({data, size}, "fuzz.npz"); });
  return 0;
}
