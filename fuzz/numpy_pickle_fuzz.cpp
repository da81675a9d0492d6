// Fuzz target: plain pickles of NumPy arrays (SMPLify's gmm_08.pkl layout, `--prior FILE`).
// Every accepted array holds exactly size() elements of its item size.
#include <cstdint>
#include <cstdio>
#include <cstdlib>

#include "io_fuzz.h"
#include "robustcap/io/numpy_pickle.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  robustcap::fuzz::expect_parse_or_error("numpy_pickle_fuzz", [&] {
    const robustcap::io::NpzFile file = robustcap::io::parse_numpy_pickle({data, size}, "fuzz.pkl");
    for (const auto& [key, array] : file.entries()) {
      if (array.data.size() != array.size() * array.item_size) {
        std::fprintf(stderr, "numpy_pickle_fuzz: '%s' has %zu bytes for %zu elements of %zu\n", key.c_str(),
                     array.data.size(), array.size(), array.item_size);
        std::abort();
      }
    }
  });
  return 0;
}
