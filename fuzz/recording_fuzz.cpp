// Fuzz target: the sensor file and the result file (an .npz checked array by array and frame by
// frame: fusion::read_sensor_recording, fusion::read_result), the two archives `run`, `eval` and
// `convert` take from users.
#include <cstdint>

#include "io_fuzz.h"
#include "robustcap/fusion/sequence_runner.h"
#include "robustcap/io/npy.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  robustcap::fuzz::expect_parse_or_error("recording_fuzz", [&] {
    const robustcap::io::NpzFile npz = robustcap::io::parse_npz({data, size}, "fuzz.npz");
    if (robustcap::fusion::is_result_layout(npz)) (void)robustcap::fusion::read_result(npz);
    else (void)robustcap::fusion::read_sensor_recording(npz);
  });
  return 0;
}
