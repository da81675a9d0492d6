// Fuzz target: camera.json (io/camera_intrinsics.h). What is accepted passes validate() and scales to
// its own image size unchanged.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "io_fuzz.h"
#include "robustcap/io/camera_intrinsics.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  robustcap::fuzz::expect_parse_or_error("camera_intrinsics_fuzz", [&] {
    const auto c = robustcap::io::parse_camera_intrinsics(
        std::string_view(reinterpret_cast<const char*>(data), size), "fuzz.json");
    c.validate();
    if (c.K_for(c.width_px, c.height_px) != c.K) {
      std::fprintf(stderr, "camera_intrinsics_fuzz: K_for(its own size) changed K\n");
      std::abort();
    }
  });
  return 0;
}
