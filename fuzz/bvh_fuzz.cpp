// Fuzz target: BVH motion files. An accepted file has parents before children and one value per
// channel per frame.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "io_fuzz.h"
#include "robustcap/io/bvh.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  robustcap::fuzz::expect_parse_or_error("bvh_fuzz", [&] {
    const auto bvh = robustcap::io::parse_bvh({reinterpret_cast<const char*>(data), size}, "fuzz.bvh");
    bool ok = bvh.values.size() == static_cast<std::size_t>(bvh.frames) * static_cast<std::size_t>(bvh.channel_count);
    for (std::size_t j = 0; j < bvh.joints.size(); ++j) ok = ok && bvh.joints[j].parent < static_cast<int>(j);
    if (!ok) {
      std::fprintf(stderr, "bvh_fuzz: an accepted file is inconsistent\n");
      std::abort();
    }
  });
  return 0;
}
