// Fuzz target: CMU ASF skeletons and AMC motions. Each input is read as an ASF file and as an AMC
// motion of the bundled tiny skeleton (tests/data/motion/tiny.asf, compiled in as ROBUSTCAP_TINY_ASF).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <string>
#include <string_view>

#include "io_fuzz.h"
#include "robustcap/io/asf_amc.h"

namespace {

const robustcap::io::AsfSkeleton& tiny_skeleton() {
  static const robustcap::io::AsfSkeleton skeleton = robustcap::io::read_asf(ROBUSTCAP_TINY_ASF);
  return skeleton;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  robustcap::fuzz::expect_parse_or_error("asf_amc_fuzz", [&] { (void)robustcap::io::parse_asf(text, "fuzz.asf"); });
  robustcap::fuzz::expect_parse_or_error("asf_amc_fuzz", [&] {
    const auto motion = robustcap::io::parse_amc(text, "fuzz.amc", tiny_skeleton());
    if (motion.values.size() != static_cast<std::size_t>(motion.frames) * static_cast<std::size_t>(motion.values_per_frame)) {
      std::fprintf(stderr, "asf_amc_fuzz: an accepted motion is inconsistent\n");
      std::abort();
    }
  });
  return 0;
}
